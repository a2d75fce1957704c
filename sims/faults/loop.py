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
from .batch import RowView, StackedPlant
from .detect import FALSE_ALARM_RATE, WINDOW, MovingSum, Threshold, isolate, make_threshold
from .goals import GoalSchedule, Step
from .parity import Parity
from .setup import (
    UAIC_VARIANT,
    Rig,
    arm_rig,
    camera_reading,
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


def _decide(ratio: np.ndarray, B: int, K: int, blind: Sequence[int] = ()) -> tuple[np.ndarray, np.ndarray]:
    """The blamed candidate per row, and whether the blame is unique: exactly one reduced model
    (that candidate left out) stays below the threshold on every sensor it keeps. An alarm no
    single sensor explains (every reduced model alarms too, e.g. a belief that lags the motion)
    blames nobody, so recovery never drops a healthy sensor for a model error."""
    consistency = np.empty((K, B))
    for k in range(K):
        kept = [s for s in range(K) if s != k]
        consistency[k] = ratio[(k + 1) * B : (k + 2) * B][:, kept].max(axis=1)
    consistency[list(blind)] = np.inf  # the Panda's joint 7: the flange camera cannot replace it
    unique = np.sum(consistency < 1.0, axis=0) == 1
    return isolate(consistency), unique


def _exclude(controller, cands: list, sup: Supervisor, rows: np.ndarray, t: float) -> None:
    """Recovery: leave the isolated sensor out of the acting model; flag a lost position."""
    for b in rows:
        sensor, joint = cands[int(sup.candidate[b])]
        try:
            controller.exclude(sensor, joint, rows=np.array([b]))
            sup.excluded[b], sup.excluded_at[b] = sup.candidate[b], t
        except ObservabilityError:
            sup.unobservable[b] = True


def _include(controller, cands: list, sup: Supervisor, rows: np.ndarray) -> None:
    """Put each row's excluded sensor back in (its gate to 1), ready for the next exclusion."""
    for b in rows:
        sensor, joint = cands[int(sup.excluded[b])]
        if joint is None:
            scale = np.array(controller.gate_sensors[:, controller.bank.names.index(sensor)])
        else:
            scale = np.array(controller.gate_encoder[:, joint])
        scale[b] = 1.0
        controller.set_precision_scale(sensor, scale, joint)
        sup.revised[b] = sup.excluded[b]
        sup.excluded[b] = -1


def _learn(controller, loop: _Loop, stats: np.ndarray) -> None:
    """Precision learning: each sensor's precision follows 1 / (its mean whitened residual per
    dimension), capped at the nominal one, so a failing sensor fades out (arXiv 2109.05870)."""
    a = loop.dt / LEARNING_TIME
    loop.ema += a * (stats / loop.dims - loop.ema)
    scale = np.clip(1.0 / np.maximum(loop.ema, 1e-12), 0.0, 1.0)
    n = loop.dims.size - 1
    controller.set_precision_scale("encoder", scale[:, :n])
    controller.set_precision_scale("camera", scale[:, n])
    # every sensor of a joint faded out: that row has lost the joint's position and stops
    loop.sup.unobservable |= ~controller.observable().all(axis=-1)


def _monitor(loop: _Loop, ratio: np.ndarray, parity, t: float) -> None:
    """Alarms, isolation (parity, then the bank) and the recovery of one tick (supervisor.py)."""
    sup, B = loop.sup, loop.B
    watched = ratio[:B].copy()
    left_out = np.flatnonzero(sup.excluded >= 0)
    watched[left_out, sup.excluded[left_out]] = 0.0  # an excluded sensor's residual no longer counts
    sup.alarms_from(watched, t)
    sup.parity_from(parity)
    if loop.groups > 1:
        bank, unique = _decide(ratio, B, loop.K, loop.blind)
    else:
        bank, unique = np.full(B, -1), np.zeros(B, bool)
    sup.candidates_from(bank, unique, t)
    if loop.recovery == "exclude":
        revise = sup.to_revise()
        if revise.any():
            _include(loop.c, loop.cands, sup, np.flatnonzero(revise))
        act = sup.to_exclude()
        if act.any():
            _exclude(loop.c, loop.cands, sup, np.flatnonzero(act), t)


@dataclass(frozen=True)
class RunOptions:
    """How a batch runs: the residual rule (``window`` ticks, 1: per tick), the stated
    false-alarm rate, the goal ``schedule`` (goals.py), the confirmation time of an isolation
    (s), the u-AIC's ``variant``, and whether to record traces."""

    window: int = WINDOW
    rate: float = FALSE_ALARM_RATE
    schedule: GoalSchedule = Step()
    confirm: float = CONFIRM_TIME
    variant: str = UAIC_VARIANT
    record: bool = False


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


@dataclass(frozen=True)
class Part:
    """One run of a shared batch (:func:`run_batches`): its scenarios, recovery, goal schedule,
    whether its traces are recorded, and optionally its own per-tick goal rows."""

    scenarios: Sequence[Scenario]
    recovery: str = "exclude"
    schedule: GoalSchedule = Step()
    record: bool = False
    goals: Goals | None = None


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
    """Several runs of controller ``kind`` ticked as one controller batch (batch.py): each part's
    result is that of :func:`run_batch` on it alone (same seed, its own plants and noise), the
    ticks' fixed costs paid once."""
    rig = plant if isinstance(plant, Rig) else arm_rig(plant)
    for part in parts:
        _check_scenarios(part.scenarios, part.recovery, T, rig)
    if not (np.isfinite(confirm) and confirm >= 0.0):
        raise ModelError(f"the confirmation time must be >= 0 s, got {confirm!r}")
    cands = candidates(rig.n_joints, ("camera",))
    controller = rig.make_controller(kind, variant)
    dims = statistic_dims(rig.n_joints, rig.camera)
    threshold = make_threshold([label(c) for c in cands], dims, dt, window, rate)
    loops, start = [], 0
    for part in parts:
        options = RunOptions(window, rate, part.schedule, float(confirm), variant, part.record)
        groups = 1 + len(cands) if part.recovery == "exclude" else 1
        rows = groups * len(part.scenarios)
        view = RowView(controller, start, start + rows)
        loops.append(
            _Loop(view, part.scenarios, rig, groups, threshold, seed, dt, part.recovery, cands, options)
        )
        start += rows
    _Shared(controller, loops, dt).run(int(round(T / dt)), [p.goals for p in parts])
    return [loop.result() for loop in loops]


class _Loop:
    """One run's objects (its block of the shared controller's rows, seen through a
    :class:`~.batch.RowView`) and its hooks of the tick (called by :class:`_Shared`)."""

    def __init__(
        self,
        controller: RowView,
        scenarios,
        rig: Rig,
        groups: int,
        threshold: Threshold,
        seed: int,
        dt: float,
        recovery: str,
        cands: list,
        options: RunOptions,
    ) -> None:
        self.c, self.scenarios, self.groups, self.th, self.dt = (
            controller,
            list(scenarios),
            groups,
            threshold,
            dt,
        )
        self.recovery, self.cands, self.options = recovery, cands, options
        self.B, self.K = len(scenarios), len(cands)
        self.goal = np.array([s.goal for s in scenarios], dtype=float)
        self.onset = np.array([s.onset for s in scenarios])
        start = np.array([s.collision[0] for s in scenarios])
        self.block = (start, start + np.array([s.collision[1] for s in scenarios]))
        self.dims = np.asarray(threshold.dims, dtype=float)
        self.th_values = threshold.values
        self.detector = MovingSum(threshold.window, (groups * self.B, self.K))
        self.rig = rig
        self._make_sensing(seed)
        self.q0 = np.array(self.plant.q, dtype=float)
        self.blind: list[int] = []  # candidates no reduced model can leave out (nothing else sees them)
        self.sup = Supervisor(self.onset, rig.n_joints, options.confirm)
        self.parity = Parity(
            rig.camera, rig.n_joints, dt, rig.encoder_std, rig.camera_variance, options.rate, rig.velocity_sum
        )
        self.ema = np.zeros((self.B, self.K))
        self.err2, self.count = np.zeros(self.B), np.zeros(self.B)
        self.traces: dict = {}
        # what one tick's hooks hand on to the next hook (see run)
        self._y: tuple[np.ndarray, ...] = ()
        self._q, self._mu = np.empty(0), np.empty(0)

    def start_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The controller rows' start (q, dq): every group of the bank starts at the plant's state."""
        g = (self.groups, 1)
        return np.tile(self.plant.q, g), np.tile(self.plant.dq, g)

    def open_bank(self) -> None:
        """The reduced models (after the controller's reset): group k leaves candidate k - 1 out."""
        for k in range(1, self.groups):
            try:
                self.c.exclude(*self.cands[k - 1], rows=slice(k * self.B, (k + 1) * self.B))
            except ObservabilityError:
                self.blind.append(k - 1)

    def _make_sensing(self, seed: int) -> None:
        """The plant (its encoders), the camera and its noise stream, and the fault injector."""
        self.plant = self.rig.make_plant(self.B, seed, self.dt)
        if hasattr(self.plant, "set_goal"):
            self.plant.set_goal(self.goal)
        self.camera = self.rig.camera
        self.rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(104729,)))
        noise = {"encoder": self.rig.encoder_std, "camera": self.rig.camera_std}
        self.inject = FaultInjector([s.faults for s in self.scenarios], noise, seed)

    # -- the hooks of the one closed loop (sims/loop.py), called through _Shared -----------
    def readings(self, i: int, y_q: np.ndarray, y_dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The encoders and the camera with the faults injected; every group of the bank gets
        the same readings (the camera's: :meth:`before`)."""
        readings = {
            "encoder": np.array(y_q, dtype=float),
            "camera": camera_reading(self.rig, self.plant.q, self.rng),
        }
        self.inject.apply(i * self.dt, readings)
        self._y = readings["encoder"], np.asarray(y_dq, dtype=float), readings["camera"]
        g = (self.groups, 1)
        return np.tile(self._y[0], g), np.tile(self._y[1], g)

    def before(self, i: int) -> np.ndarray:
        """What the rows hold before the update; returns the camera rows this part reads."""
        self._q = self.plant.q.copy()
        self._mu = np.array(self.c.mu[: self.B])  # the acting model's belief before the update
        return np.tile(self._y[2], (self.groups, 1))

    def after(self, i: int, u_bank: np.ndarray, res: dict) -> np.ndarray:
        """Detection, isolation and recovery of the tick (``res``: these rows' sensor residuals);
        only group 0's torque reaches the plant."""
        t, B = i * self.dt, self.B
        u = np.array(u_bank[:B])
        stats = np.concatenate([res["encoder"], res["camera"][:, None]], axis=1)
        ratio = self.detector.push(stats) / self.th_values
        _monitor(self, ratio, self.parity.push(*self._y), t)
        if self.recovery == "precision-learning":
            _learn(self.c, self, stats[:B])
        u[self.sup.unobservable] = 0.0  # never drive on garbage: a row that lost a joint stops
        after = t >= self.onset
        self.err2 += after * np.mean((self.plant.q - self._mu) ** 2, axis=1)
        self.count += after
        if self.traces:
            tr = self.traces
            tr["ratio"][i], tr["stats"][i], tr["q"][i], tr["mu"][i] = ratio[:B], stats[:B], self._q, self._mu
        return u

    def blocked(self, i: int) -> np.ndarray:
        t = i * self.dt
        return (self.block[0] < t) & (t < self.block[1])

    def bank_goals(self, goals: Goals | None) -> Goals:
        """The goal rows of every group of the bank, per tick: ``goals`` [B, n] a tick when given,
        else the goal schedule's (the hook goals.py fills; a velocity for the u-AIC only)."""
        tile = (self.groups, 1)
        if goals is None:
            schedule, velocity = self.options.schedule, self.c.uses_velocity_reference

            def scheduled(t: np.ndarray) -> tuple[list, list]:
                rows = [schedule.at(float(tk), self.q0, self.goal) for tk in t]
                return [g for g, _ in rows], [v if velocity else None for _, v in rows]

            goals = Goals(scheduled)

        def rows(t: np.ndarray) -> tuple[list, list]:
            goal_rows, velocity_rows = goals.rows(t)
            return (
                [np.tile(g, tile) for g in goal_rows],
                [None if v is None else np.tile(v, tile) for v in velocity_rows],
            )

        return Goals(rows)

    def start_traces(self, ticks: int) -> None:
        n = self.rig.n_joints
        shapes = (("ratio", self.K), ("stats", self.K), ("q", n), ("mu", n))
        self.traces = {k: np.empty((ticks, self.B, m)) for k, m in shapes}

    def result(self) -> LoopResult:
        s = self.sup
        rmse = np.sqrt(self.err2 / np.maximum(self.count, 1))
        rmse[self.count == 0] = np.nan
        if self.traces:
            self.traces["t"] = np.arange(self.traces["q"].shape[0]) * self.dt
        return LoopResult(
            s.alarms,
            s.detected_at,
            s.blamed,
            s.excluded,
            s.unobservable,
            rmse,
            s.isolated_at,
            s.alarm_times,
            self.th,
            self.cands,
            s,
            self.traces,
            self.parity.as_dict(),
        )


class _Shared:
    """The parts' runs ticked through the one closed loop (sims/loop.py) as one controller batch:
    the plants stacked, each hook split by rows and handed to each part (batch.py)."""

    def __init__(self, controller, loops: list[_Loop], dt: float) -> None:
        self.c, self.loops, self.dt = controller, loops, dt
        rows = np.cumsum([0] + [loop.groups * loop.B for loop in loops])
        plants = np.cumsum([0] + [loop.B for loop in loops])
        self.rows = [slice(a, b) for a, b in zip(rows[:-1], rows[1:])]
        self.plant_rows = [slice(a, b) for a, b in zip(plants[:-1], plants[1:])]
        self.plant = StackedPlant([loop.plant for loop in loops])
        starts = [loop.start_state() for loop in loops]
        controller.reset(np.concatenate([q for q, _ in starts]), np.concatenate([dq for _, dq in starts]))
        for loop in loops:
            loop.open_bank()

    def _readings(self, i: int, y_q: np.ndarray, y_dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = [loop.readings(i, y_q[r], y_dq[r]) for loop, r in zip(self.loops, self.plant_rows)]
        return np.concatenate([q for q, _ in out]), np.concatenate([dq for _, dq in out])

    def _before(self, i: int) -> None:
        self.c.read(camera=np.concatenate([loop.before(i) for loop in self.loops]))

    def _after(self, i: int, u_bank: np.ndarray) -> np.ndarray:
        res = self.c.sensor_residuals()
        out = []
        for loop, r in zip(self.loops, self.rows):
            out.append(loop.after(i, u_bank[r], {k: v[r] for k, v in res.items()}))
        return np.concatenate(out)

    def _blocked(self, i: int) -> np.ndarray:
        return np.concatenate([loop.blocked(i) for loop in self.loops])

    def _goals(self, goals: list[Goals | None]) -> Goals:
        parts = [loop.bank_goals(g) for loop, g in zip(self.loops, goals)]

        def rows(t: np.ndarray) -> tuple[list, list]:
            each = [p.rows(t) for p in parts]
            goal_rows = [np.concatenate(k) for k in zip(*[g for g, _ in each])]
            velocity = [v for _, v in each]
            given = {v[0] is not None for v in velocity if len(v)}
            if given == {False}:  # the AIC: no velocity reference
                return goal_rows, [None] * len(t)
            if given == {True, False}:
                raise ModelError("the parts of a shared batch give a goal velocity in some runs only")
            return goal_rows, [np.concatenate(k) for k in zip(*velocity)]

        return Goals(rows)

    def run(self, ticks: int, goals: list[Goals | None]) -> None:
        """``ticks`` ticks through the one closed loop, the plants one tick behind the controller."""
        for loop in self.loops:
            if loop.options.record:
                loop.start_traces(ticks)
        hooks = Hooks(readings=self._readings, before=self._before, after=self._after, blocked=self._blocked)
        u0 = np.zeros(np.shape(self.plant.q))
        loop = ClosedLoop(self.c, self.plant, self._goals(goals), dt=self.dt, hooks=hooks, delay=True, u0=u0)
        loop.run(ticks)
