"""The closed loop with faults: sense, inject, step the controller, detect, isolate, recover.

One batch holds every scenario (row b) and, for isolation, a bank of reduced models: the
controller's batch is (1 + K) x B rows, group 0 the model that acts, group k (1..K) the same
controller with candidate k (an encoder joint, the camera) left out, fed the same readings.
Only group 0's torque reaches the plant. At group 0's first alarm in a row, isolation blames
the candidate whose reduced model is the most consistent (:func:`~.detect.isolate`): the
faulty sensor is absent from exactly that model, so the cross-talk a faulty encoder causes in
the camera's residual (through the shared belief) does not mislead it, where the largest
residual would (the less precise sensor shows the larger whitened residual).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from factorgraph_ai import ModelError
from factorgraph_ai.models import ObservabilityError

from ..loop import ClosedLoop, Goals, Hooks
from .batch import Gates, StackedPlant
from .detect import FALSE_ALARM_RATE, WINDOW, MovingSum, Threshold, isolate, make_threshold
from .goals import GoalSchedule, Step
from .parity import Parity
from .setup import (
    UAIC_VARIANT,
    Rig,
    arm_rig,
    camera_noise,
    candidates,
    label,
    statistic_dims,
)
from .spec import Fault, FaultInjector, check_fault
from .supervisor import CONFIRM_TIME, Supervisor

RECOVERIES = ("exclude", "precision-learning", "none")
#: the precision learner's time constant (s): how fast a failing sensor fades out
LEARNING_TIME = 0.05


@dataclass(frozen=True)
class Scenario:
    """One row: a goal [n], a collision (start, duration) in s, its faults, a name."""

    goal: tuple[float, ...]
    collision: tuple[float, float] = (0.0, 0.0)
    faults: tuple[Fault, ...] = ()
    name: str = "healthy"

    @property
    def onset(self) -> float:
        return min((f.at for f in self.faults), default=np.inf)


@dataclass
class LoopResult:
    """Per row: alarm events, the first alarm at or after the onset (NaN: none), the blamed
    candidate (-1: none) and when, the excluded candidate, loss of observability, the RMS of
    q - mu after the onset; the threshold; and, when recorded, the moving sums / threshold."""

    alarms: np.ndarray
    detected_at: np.ndarray
    blamed: np.ndarray
    excluded: np.ndarray
    unobservable: np.ndarray
    rmse_after_onset: np.ndarray
    isolated_at: np.ndarray
    alarm_times: list
    threshold: Threshold
    candidates: list
    supervisor: Supervisor  # every tick's records, for the counting (counting.py)
    traces: dict = field(default_factory=dict)
    parity: dict = field(default_factory=dict)


def _check_scenarios(scenarios: Sequence[Scenario], recovery: str, T: float, rig: Rig) -> None:
    if recovery not in RECOVERIES:
        raise ModelError(f"unknown recovery '{recovery}'; choose from {', '.join(RECOVERIES)}")
    for s in scenarios:
        for f in s.faults:
            check_fault(f, {"encoder": rig.n_joints, "camera": rig.camera.dim}, rig.n_joints, T)


def _decide(
    ratio: np.ndarray, B: int, E: int, K: int, blind: Sequence[int] = ()
) -> tuple[np.ndarray, np.ndarray]:
    """The blamed candidate per row, and whether the blame is unique: exactly one reduced model
    (that candidate left out) stays below the threshold on every sensor it keeps. An alarm no
    single sensor explains (every reduced model alarms too, e.g. a belief that lags the motion)
    blames nobody, so recovery never drops a healthy sensor for a model error. The bank's
    reduced models follow the B acting rows, K groups of the first E rows (-1 / False beyond)."""
    bank, unique = np.full(B, -1), np.zeros(B, bool)
    if E == 0:
        return bank, unique
    # group k's largest ratio over the sensors it keeps: its own column k masked out (-inf), all
    # groups in one max (a max picks one of its inputs, so the numbers are the loop's exactly)
    groups = ratio[B : B + K * E].reshape(K, E, K).copy()
    groups[np.arange(K), :, np.arange(K)] = -np.inf
    consistency = groups.max(axis=2)
    consistency[list(blind)] = np.inf  # the Panda's joint 7: the flange camera cannot replace it
    bank[:E], unique[:E] = isolate(consistency), np.sum(consistency < 1.0, axis=0) == 1
    return bank, unique


def _exclude(gates: Gates, cands: list, sup: Supervisor, rows: np.ndarray, t: float) -> None:
    """Recovery: leave the isolated sensor out of the acting model; flag a lost position."""
    for b in rows:
        sensor, joint = cands[int(sup.candidate[b])]
        try:
            gates.exclude(sensor, joint, rows=np.array([b]))
            sup.excluded[b], sup.excluded_at[b] = sup.candidate[b], t
        except ObservabilityError:
            sup.unobservable[b] = True


def _include(gates: Gates, cands: list, sup: Supervisor, rows: np.ndarray) -> None:
    """Put each row's excluded sensor back in (its gate to 1), ready for the next exclusion."""
    for b in rows:
        sensor, joint = cands[int(sup.excluded[b])]
        gates.set_precision_scale(sensor, 1.0, joint, rows=np.array([b]))
        sup.revised[b] = sup.excluded[b]
        sup.excluded[b] = -1


def _learn(gates: Gates, loop: _Loop, stats: np.ndarray) -> None:
    """Precision learning on the learning runs' rows: each sensor's precision follows 1 / (its
    mean whitened residual per dimension), capped at the nominal one, so a failing sensor
    fades out (arXiv 2109.05870)."""
    rows = loop.learning
    a = loop.dt / LEARNING_TIME
    loop.ema[rows] += a * (stats[rows] / loop.dims - loop.ema[rows])
    scale = np.clip(1.0 / np.maximum(loop.ema[rows], 1e-12), 0.0, 1.0)
    n = loop.dims.size - 1
    gates.set_precision_scale("encoder", scale[:, :n], rows=rows)
    gates.set_precision_scale("camera", scale[:, n], rows=rows)
    # every sensor of a joint faded out: that row has lost the joint's position and stops
    # (a row that lost it stays stopped: only the others are tested again)
    watched = rows[~loop.sup.unobservable[rows]]
    if watched.size:
        loop.sup.unobservable[watched] = ~gates.observable(watched).all(axis=-1)


def _monitor(loop: _Loop, ratio: np.ndarray, parity, t: float) -> None:
    """Alarms, isolation (parity, then the bank) and the recovery of one tick (supervisor.py);
    recovery acts on the exclusion runs' rows only."""
    sup, B = loop.sup, loop.B
    watched = ratio[:B].copy()
    left_out = np.flatnonzero(sup.excluded >= 0)
    watched[left_out, sup.excluded[left_out]] = 0.0  # an excluded sensor's residual no longer counts
    sup.alarms_from(watched, t)
    sup.parity_from(parity)
    bank, unique = _decide(ratio, B, loop.E, loop.K, loop.blind)
    sup.candidates_from(bank, unique, t)
    if loop.E:
        revise = sup.to_revise()[: loop.E]
        if revise.any():
            _include(loop.gates, loop.cands, sup, np.flatnonzero(revise))
        act = sup.to_exclude()[: loop.E]
        if act.any():
            _exclude(loop.gates, loop.cands, sup, np.flatnonzero(act), t)


@dataclass(frozen=True)
class Part:
    """One run of a shared batch (:func:`run_batches`): its scenarios, recovery, goal schedule,
    whether its traces are recorded, and optionally its own per-tick goal rows
    (:class:`~factorgraph_ai.sims.loop.Goals`, [B, n] a tick)."""

    scenarios: Sequence[Scenario]
    recovery: str = "exclude"
    schedule: GoalSchedule = Step()
    record: bool = False
    goals: Goals | None = None


def run_batch(
    kind: str,
    scenarios: Sequence[Scenario],
    plant: str | Rig = "analytic",
    T: float = 8.0,
    dt: float = 1e-3,
    seed: int = 0,
    recovery: str = "exclude",
    window: int = WINDOW,
    rate: float = FALSE_ALARM_RATE,
    record: bool = False,
    variant: str = UAIC_VARIANT,
    schedule: GoalSchedule | None = None,
    confirm: float = CONFIRM_TIME,
    goals: Goals | None = None,
) -> LoopResult:
    """Every scenario as one batch for controller ``kind`` ("AIC" or "u-AIC"; ``variant``: the
    u-AIC's), tracking ``schedule`` (goals.py; default the Table I step), or ``goals``: any
    per-tick goal rows of the scenarios (:class:`~factorgraph_ai.sims.loop.Goals`, [B, n] a tick)."""
    part = Part(scenarios, recovery, schedule or Step(), record, goals)
    return run_batches(kind, [part], plant, T, dt, seed, window, rate, variant, confirm)[0]


def run_batches(
    kind: str,
    parts: Sequence[Part],
    plant: str | Rig = "analytic",
    T: float = 8.0,
    dt: float = 1e-3,
    seed: int = 0,
    window: int = WINDOW,
    rate: float = FALSE_ALARM_RATE,
    variant: str = UAIC_VARIANT,
    confirm: float = CONFIRM_TIME,
) -> list[LoopResult]:
    """Several runs of controller ``kind`` ticked as one batch: each part keeps its own plants,
    noise streams and fault injector (seeded as :func:`run_batch` seeds a run alone), and
    every row is computed on its own, so each part's result is that of :func:`run_batch` on it
    alone, while the ticks' fixed costs are paid once for all of them."""
    rig = plant if isinstance(plant, Rig) else arm_rig(plant)
    for part in parts:
        _check_scenarios(part.scenarios, part.recovery, T, rig)
    if not (np.isfinite(confirm) and confirm >= 0.0):
        raise ModelError(f"the confirmation time must be >= 0 s, got {confirm!r}")
    order = sorted(range(len(parts)), key=lambda k: parts[k].recovery != "exclude")  # banked rows first
    cands = candidates(rig.n_joints, ("camera",))
    controller = rig.make_controller(kind, variant)
    dims = statistic_dims(rig.n_joints, rig.camera)
    threshold = make_threshold([label(c) for c in cands], dims, dt, window, rate)
    loop = _Loop(controller, [parts[k] for k in order], rig, threshold, seed, dt, cands, float(confirm))
    loop.run(int(round(T / dt)))
    results = loop.results()
    return [results[order.index(k)] for k in range(len(parts))]


class _Sensing:
    """One part's plants, camera noise stream and fault injector, seeded as a run of its own."""

    def __init__(self, part: Part, rig: Rig, seed: int, dt: float) -> None:
        self.part, self.rig, self.dt = part, rig, dt
        self.goal = np.array([s.goal for s in part.scenarios], dtype=float)
        self.plant = rig.make_plant(len(part.scenarios), seed, dt)
        if hasattr(self.plant, "set_goal"):
            self.plant.set_goal(self.goal)
        self.q0 = np.array(self.plant.q, dtype=float)
        self.rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(104729,)))
        noise = {"encoder": rig.encoder_std, "camera": rig.camera_std}
        self.inject = FaultInjector([s.faults for s in part.scenarios], noise, seed)

    def read(self, t: float, y_q: np.ndarray, camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The encoders and the camera (its mean at the true q given) with this part's noise
        and faults."""
        readings = {
            "encoder": np.array(y_q, dtype=float),
            "camera": camera + camera_noise(self.rig, camera.shape, self.rng),
        }
        self.inject.apply(t, readings)
        return readings["encoder"], readings["camera"]

    def goals(self, velocity: bool) -> Goals:
        """This part's goal rows per tick: its own ``goals``, else its schedule's."""
        if self.part.goals is not None:
            return self.part.goals
        schedule = self.part.schedule

        def scheduled(t: np.ndarray) -> tuple[list, list]:
            rows = [schedule.at(float(tk), self.q0, self.goal) for tk in t]
            return [g for g, _ in rows], [v if velocity else None for _, v in rows]

        return Goals(scheduled)


class _Loop:
    """The parts' runs as one batch and its ticks. Rows: the B acting rows (the parts' scenarios,
    the exclusion runs' first), then the bank: K groups of the E exclusion rows, group k the
    same controller with candidate k left out, fed the same readings."""

    def __init__(self, controller, parts: list[Part], rig: Rig, threshold: Threshold, seed: int,
                 dt: float, cands: list, confirm: float) -> None:  # fmt: skip
        self.c, self.gates, self.parts, self.rig, self.th, self.dt = (
            controller, Gates(controller), parts, rig, threshold, dt
        )  # fmt: skip
        self.cands, self.K = cands, len(cands)
        self.sensing = [_Sensing(part, rig, seed, dt) for part in parts]
        sizes = [len(part.scenarios) for part in parts]
        edges = np.cumsum([0] + sizes)
        self.blocks = [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]
        self.B = int(edges[-1])
        self.E = sum(n for n, part in zip(sizes, parts) if part.recovery == "exclude")
        self.learning = np.flatnonzero(
            np.concatenate(
                [np.full(n, part.recovery == "precision-learning") for n, part in zip(sizes, parts)]
            )
        )
        scenarios = [s for part in parts for s in part.scenarios]
        self.onset = np.array([s.onset for s in scenarios])
        start = np.array([s.collision[0] for s in scenarios])
        self.block = (start, start + np.array([s.collision[1] for s in scenarios]))
        self.dims = np.asarray(threshold.dims, dtype=float)
        self.th_values = threshold.values
        self.detector = MovingSum(threshold.window, (self.B + self.K * self.E, self.K))
        plants = [s.plant for s in self.sensing]
        self.plant = plants[0] if len(plants) == 1 else StackedPlant(plants)  # one run: its own plant
        self._open_bank()
        self.sup = Supervisor(self.onset, rig.n_joints, confirm)
        self.parity = Parity(
            rig.camera,
            rig.n_joints,
            dt,
            rig.encoder_std,
            rig.camera_variance,
            threshold.rate,
            rig.velocity_sum,
        )
        self.ema = np.zeros((self.B, self.K))
        self.err2, self.count = np.zeros(self.B), np.zeros(self.B)
        self.traces: dict = {}
        # what one tick's hooks hand on to the next hook (see run)
        self._y: tuple[np.ndarray, ...] = ()
        self._q, self._mu = np.empty(0), np.empty(0)

    def _bank(self, x: np.ndarray) -> np.ndarray:
        """Rows for the whole batch: the acting rows, then K copies of the exclusion rows."""
        return np.concatenate([x] + [x[: self.E]] * self.K)

    def _open_bank(self) -> None:
        """Reset the controller at the plants' state, then leave each group's candidate out."""
        self.c.reset(self._bank(self.plant.q), self._bank(self.plant.dq))
        self.blind: list[int] = []  # candidates no reduced model can leave out (nothing else sees them)
        for k in range(self.K if self.E else 0):
            try:
                sensor, joint = self.cands[k]
                self.gates.exclude(
                    sensor, joint, rows=np.arange(self.B + k * self.E, self.B + (k + 1) * self.E)
                )
            except ObservabilityError:
                self.blind.append(k)

    # -- the hooks of the one closed loop (sims/loop.py) ------------------------------------
    def _readings(self, i: int, y_q: np.ndarray, y_dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The encoders and the camera with the faults injected; every group of the bank gets
        the same readings (the camera's goes in at :meth:`_before`)."""
        camera = self.rig.camera.mean(self.plant.q)  # every row's at once (each row's its own)
        read = [s.read(i * self.dt, y_q[rows], camera[rows]) for s, rows in zip(self.sensing, self.blocks)]
        encoder, camera = np.concatenate([r[0] for r in read]), np.concatenate([r[1] for r in read])
        self._y = encoder, np.asarray(y_dq, dtype=float), camera
        return self._bank(encoder), self._bank(self._y[1])

    def _before(self, i: int) -> None:
        self._q = self.plant.q.copy()
        self._mu = np.array(self.c.mu[: self.B])  # the acting model's belief before the update
        self.c.read(camera=self._bank(self._y[2]))

    def _after(self, i: int, u_bank: np.ndarray) -> np.ndarray:
        """Detection, isolation and recovery of the tick; only the acting rows' torque reaches the plants."""
        t, B = i * self.dt, self.B
        u = np.array(u_bank[:B])
        res = self.c.sensor_residuals()
        stats = np.concatenate([res["encoder"], res["camera"][:, None]], axis=1)
        ratio = self.detector.push(stats) / self.th_values
        _monitor(self, ratio, self.parity.push(*self._y), t)
        if self.learning.size:
            _learn(self.gates, self, stats[:B])
        u[self.sup.unobservable] = 0.0  # never drive on garbage: a row that lost a joint stops
        after = t >= self.onset
        self.err2 += after * np.mean((self.plant.q - self._mu) ** 2, axis=1)
        self.count += after
        if self.traces:
            tr = self.traces
            tr["ratio"][i], tr["stats"][i], tr["q"][i], tr["mu"][i] = ratio[:B], stats[:B], self._q, self._mu
        return u

    def _blocked(self, i: int) -> np.ndarray:
        t = i * self.dt
        return (self.block[0] < t) & (t < self.block[1])

    def _goals(self) -> Goals:
        """Every row's goal (and, for the u-AIC, goal velocity) per tick: the parts' rows stacked."""
        velocity = self.c.uses_velocity_reference
        parts = [s.goals(velocity) for s in self.sensing]

        def rows(t: np.ndarray) -> tuple[list, list]:
            each = [p.rows(t) for p in parts]
            goal_rows = [self._bank(np.concatenate(k)) for k in zip(*[g for g, _ in each])]
            given = {v[0] is not None for _, v in each if len(v)}
            if given != {True}:
                if given == {True, False}:
                    raise ModelError("the parts of a shared batch give a goal velocity in some runs only")
                return goal_rows, [None] * len(t)
            return goal_rows, [self._bank(np.concatenate(k)) for k in zip(*[v for _, v in each])]

        return Goals(rows)

    def run(self, ticks: int) -> None:
        """``ticks`` ticks through the one closed loop, the plants one tick behind the controller."""
        if any(part.record for part in self.parts):
            shapes = (
                ("ratio", self.K),
                ("stats", self.K),
                ("q", self.rig.n_joints),
                ("mu", self.rig.n_joints),
            )
            self.traces = {k: np.empty((ticks, self.B, m)) for k, m in shapes}
        hooks = Hooks(readings=self._readings, before=self._before, after=self._after, blocked=self._blocked)
        u0 = np.zeros(np.shape(self.plant.q))
        loop = ClosedLoop(self.c, self.plant, self._goals(), dt=self.dt, hooks=hooks, delay=True, u0=u0)
        loop.run(ticks)

    def results(self) -> list[LoopResult]:
        """Each part's result, its rows cut out of the batch's."""
        rmse = np.sqrt(self.err2 / np.maximum(self.count, 1))
        rmse[self.count == 0] = np.nan
        out = []
        for part, rows in zip(self.parts, self.blocks):
            s = self.sup.rows(rows)
            traces = {}
            if part.record:
                traces = {k: v[:, rows].copy() for k, v in self.traces.items()}
                traces["t"] = np.arange(traces["q"].shape[0]) * self.dt
            out.append(
                LoopResult(
                    s.alarms,
                    s.detected_at,
                    s.blamed,
                    s.excluded,
                    s.unobservable,
                    rmse[rows],
                    s.isolated_at,
                    s.alarm_times,
                    self.th,
                    self.cands,
                    s,
                    traces,
                    self.parity.as_dict(),
                )  # fmt: skip
            )
        return out
