"""Closed-loop simulation of a controller on the 2-DOF arm, and the recorded trajectory.

The ticks run through the one closed loop (:class:`~factorgraph_ai.sims.loop.ClosedLoop`)
with this protocol's hooks; the plant comes from :data:`ARM_PLANTS` by name.

Protocol per tick i (t_i = i dt), as in the authors' script:

1. the sensors read the current plant state (y_q, y_q' with noise);
2. the beliefs the controller holds at the start of the tick (``controller.mu``,
   ``controller.mu_p``, i.e. before this tick's update) are taken for the record, beside
   q_i, as the authors' script records them;
3. ``u_i = controller.step(y_q, y_q', goal, goal_velocity=...)``;
4. the tick is recorded (state q_i, q'_i, the torque u_i just computed, the beliefs of
   step 2, and the free energy / SPE of this tick's update, which are evaluated on the
   tick's readings and its pre-update beliefs) and handed to the accumulators (which get
   the same pre-update ``mu``) and the callback;
5. the plant steps with the *previous* torque u_{i-1} (u_{-1} = 0): the one-tick
   actuation delay is the loop's (``ClosedLoop(delay=True)``), not the plants';
   trials with t_c < t_i < t_c + duration are blocked for that step (analytic plant:
   frozen; MuJoCo plant: obstacle in place).

The controller interface (implemented by the models package)::

    controller.reset(q0, dq0)                                 # arrays [B, 2] (or [2])
    u = controller.step(y_q, y_dq, goal, goal_velocity=None)  # -> [B, 2] (or [2]) torque
    controller.mu, controller.mu_p                            # current beliefs, [B, 2] (or [2])
    controller.free_energy, controller.spe                    # this tick's values, [B] or scalar

For a goal of shape [2] (one unbatched trial) the controller sees [2]-shaped arrays and
the trajectory has no batch axis; for a goal [B, 2] everything carries a leading B.
Accumulators always see [B, 2] arrays (B = 1 for an unbatched run).

Memory: with ``record=True`` the trajectory holds 7 arrays of B x N x 2 float64 (400
trials x 20000 ticks is about 0.9 GB); Table I runs use ``record=False`` with
:class:`~factorgraph_ai.sims.metrics.MetricAccumulator` (O(B) memory).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai.files import atomic_path

from ..loop import ClosedLoop, CollisionWindows, Goals, Hooks, Tape
from ..mujoco_health import SimulationError, check_torque
from ..plant import PlantRegistry

if TYPE_CHECKING:
    from .mujoco_plant import MujocoArm2Dof
    from .plant import Arm2Dof, Arm2DofParams

__all__ = ["Trajectory", "TrajectoryFileError", "simulate", "make_plant", "PLANTS", "ARM_PLANTS"]


class TrajectoryFileError(ValueError):
    """A trajectory file that does not exist or is not a saved :class:`Trajectory`."""


@dataclass
class Trajectory:
    """A simulated run.

    ``t`` [N] (s); ``q``, ``dq``, ``u``, ``mu``, ``mu_p`` [B, N, 2] (or [N, 2]);
    ``free_energy``, ``spe`` [B, N] (or [N]); ``goal`` [B, 2] (or [2]). At tick i,
    ``q``/``dq`` are the state the sensors read, ``u`` the torque computed (applied at
    tick i+1), ``mu``/``mu_p`` the beliefs held at the start of the tick (before its update;
    ``mu[:, 0]`` is the reset belief), ``free_energy``/``spe`` this tick's values;
    ``collision_start``, ``collision_duration`` [B] (or scalars; 0 without collision);
    ``q_final``, ``dq_final`` the state after the last plant step; ``plant`` its name;
    ``dt`` the tick. With ``record=False`` the per-tick arrays have N = 0.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    mu: np.ndarray
    mu_p: np.ndarray
    free_energy: np.ndarray
    spe: np.ndarray
    goal: np.ndarray
    collision_start: np.ndarray
    collision_duration: np.ndarray
    q_final: np.ndarray
    dq_final: np.ndarray
    plant: str = "analytic"
    dt: float = 1e-3
    T: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def batched(self) -> bool:
        return np.ndim(self.goal) == 2

    @property
    def batch(self) -> int:
        return int(np.shape(self.goal)[0]) if self.batched else 1

    def metrics(self, threshold: float | None = None) -> dict:
        """Table I metrics of the recorded run (see :func:`factorgraph_ai.sims.metrics.trial_metrics`)."""
        from ..metrics import SETTLING_THRESHOLD, trial_metrics

        if self.t.size == 0:
            raise ValueError("this trajectory was simulated with record=False; use accumulators for metrics")
        th = SETTLING_THRESHOLD if threshold is None else threshold
        return trial_metrics(self.t, self.q, self.mu, self.goal, self.collision_start, T=self.T, threshold=th)

    # -- files --------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> str:
        """Write to ``path`` as .npz (through a temporary file renamed into place, so a
        crash never leaves a half-written file). Returns the path."""
        path = os.fspath(path)
        arrays = {f.name: np.asarray(getattr(self, f.name)) for f in fields(self) if f.name != "extra"}
        for k, v in self.extra.items():
            arrays[f"extra__{k}"] = np.asarray(v)
        with atomic_path(path) as tmp, open(tmp, "wb") as handle:
            # numpy's type hints read **kwds as also feeding allow_pickle: bool; these keys are field
            # names, never "allow_pickle"
            np.savez(handle, **arrays)  # type: ignore[arg-type]
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Trajectory:
        """Read a file written by :meth:`save`; :class:`TrajectoryFileError` names the file otherwise."""
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise TrajectoryFileError(f"trajectory file {path!r} does not exist")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as exc:  # zipfile.BadZipFile, ValueError, OSError, EOFError ...
            raise TrajectoryFileError(f"trajectory file {path!r} is not a readable .npz file: {exc}") from exc
        names = [f.name for f in fields(cls) if f.name != "extra"]
        missing = [n for n in names if n not in data]
        if missing:
            raise TrajectoryFileError(f"trajectory file {path!r} lacks the arrays {missing}")
        kw = {n: data[n] for n in names}
        kw["plant"] = str(kw["plant"])
        kw["dt"] = float(kw["dt"])
        kw["T"] = float(kw["T"])
        kw["extra"] = {k[len("extra__") :]: v for k, v in data.items() if k.startswith("extra__")}
        return cls(**kw)


def _analytic(batch: int, *, mujoco_mode: str = "path", **options: Any) -> Arm2Dof:
    from .plant import Arm2Dof

    return Arm2Dof(batch, **options)


def _mujoco(batch: int, *, params: Any = None, mujoco_mode: str = "path", **options: Any) -> MujocoArm2Dof:
    from .mujoco_plant import MujocoArm2Dof
    from .plant import Arm2DofParams

    if params is not None and not isinstance(params, Arm2DofParams):
        raise ValueError(
            "the MuJoCo plant takes one Arm2DofParams for the whole batch; "
            "one arm per trial needs plant='analytic'"
        )
    return MujocoArm2Dof(batch, params=params, mode=mujoco_mode, **options)


#: the 2-DOF arm's plants by name (a new plant registers here and every command can run it)
ARM_PLANTS = PlantRegistry("2-DOF arm")
ARM_PLANTS.register("analytic", _analytic)
ARM_PLANTS.register("mujoco", _mujoco)
PLANTS = ARM_PLANTS.names()


def make_plant(
    plant: str,
    batch: int,
    *,
    dt: float = 1e-3,
    noise_std: ArrayLike = 1e-3,
    seed: int = 0,
    trial_ids: ArrayLike | None = None,
    params: Arm2DofParams | Sequence[Arm2DofParams] | None = None,
    q0: ArrayLike | None = None,
    mujoco_mode: str = "path",
) -> Arm2Dof | MujocoArm2Dof:
    """A plant object from its name in :data:`ARM_PLANTS` ("analytic" or "mujoco")."""
    options = dict(dt=dt, noise_std=noise_std, seed=seed, trial_ids=trial_ids, params=params, q0=q0)
    return ARM_PLANTS.make(plant, batch, mujoco_mode=mujoco_mode, **options)  # type: ignore[return-value]


def _belief(controller: Any, name: str, B: int, shape: tuple[int, ...], required: bool = True) -> np.ndarray:
    v = getattr(controller, name, None)
    if type(v) is np.ndarray and v.shape == (B,) + shape:  # a batched controller's own array: as it is
        return v
    if v is None:
        if required:
            raise AttributeError(f"the controller has no attribute {name!r} (needed by simulate)")
        return np.full((B,) + shape, np.nan)
    a = np.asarray(v, dtype=float)
    if a.size == B * int(np.prod(shape, dtype=int)):
        return a.reshape((B,) + shape)
    return np.broadcast_to(a, (B,) + shape)


# -- the set-up of a run, done once before the ticks ---------------------------------------
@dataclass(frozen=True)
class _Run:
    """What every tick of a run shares: the batch, the tick count and length, the goal as
    the controller sees it, ``view`` (batch arrays [B, ...] -> the controller's shape: the
    same for a batched run, row 0 for an unbatched one), and the collision windows."""

    batch: int
    ticks: int
    dt: float
    goal: np.ndarray
    goal_velocity: np.ndarray | None
    view: Callable[[np.ndarray], np.ndarray]
    windows: CollisionWindows


@dataclass
class _Record:
    """The per-tick arrays of a run: [B, N, 2] and, for the scalars, [B, N] (N = 0 when not recorded)."""

    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    mu: np.ndarray
    mu_p: np.ndarray
    free_energy: np.ndarray
    spe: np.ndarray

    @classmethod
    def empty(cls, batch: int, ticks: int) -> _Record:
        pairs = {k: np.empty((batch, ticks, 2)) for k in ("q", "dq", "u", "mu", "mu_p")}
        return cls(**pairs, free_energy=np.empty((batch, ticks)), spe=np.empty((batch, ticks)))

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The seven arrays in field order, for the tick loop to hold as local names."""
        return (self.q, self.dq, self.u, self.mu, self.mu_p, self.free_energy, self.spe)


def _goal_batch(goal: ArrayLike) -> tuple[np.ndarray, bool]:
    """The goal as [B, 2], and whether the run is batched (a [2] goal is one unbatched trial)."""
    goal_a = np.asarray(goal, dtype=float)
    if goal_a.ndim == 1 and goal_a.shape == (2,):
        return goal_a[None, :], False
    if goal_a.ndim == 2 and goal_a.shape[1] == 2 and goal_a.shape[0] >= 1:
        return goal_a, True
    raise ValueError(f"goal must have shape [2] or [B, 2], got {goal_a.shape}")


def _tick_count(T: float, dt: float) -> int:
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"T must be a positive number of seconds, got {T!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    N = int(round(T / dt))
    if N < 1:
        raise ValueError(f"T = {T} is shorter than one tick of {dt}")
    return N


def _plant_for(plant: str | Any, B: int, **options: Any) -> tuple[Any, str]:
    """The plant object and its name: built by :func:`make_plant` from a name, or checked
    against the batch when the caller passes an object."""
    if isinstance(plant, str):
        return make_plant(plant, B, **options), plant
    if getattr(plant, "batch", B) != B:
        raise ValueError(f"the plant object has batch {plant.batch}, the goal has {B} trials")
    return plant, type(plant).__name__


def _as_list(accumulators: Any) -> list:
    if accumulators is None:
        return []
    return list(accumulators) if isinstance(accumulators, (list, tuple)) else [accumulators]


def _whole_batch(x: np.ndarray) -> np.ndarray:
    return x


def _only_trial(x: np.ndarray) -> np.ndarray:
    return x[0]


def _progress_bar(N: int, plant_name: str, B: int) -> Any:
    from tqdm.auto import tqdm

    # disable=None: a bar on a terminal only, so logs and CI output stay clean
    return tqdm(total=N, unit="tick", desc=f"simulate {plant_name} B={B}", disable=None)


def _close_bar(bar: Any, N: int) -> None:
    if bar is not None:
        bar.update(N - bar.n)
        bar.close()


# -- the ticks: the one closed loop (sims/loop.py) with this protocol's hooks --------------
class _Ticks:
    """The 2-DOF protocol's hooks on :class:`~factorgraph_ai.sims.loop.ClosedLoop`: the beliefs
    held before the update, the record, the accumulators and the callback of each tick."""

    def __init__(
        self, controller: Any, plant: Any, run: _Run, rec: _Record, record: bool, accs: list, callback: Any
    ) -> None:
        self.controller, self.plant, self.run, self.record = controller, plant, run, record
        self.accs, self.callback, self.rec = accs, callback, rec.arrays()
        self.B, self.dt = run.batch, run.dt
        self.mu: np.ndarray | None = None
        self.mu_p: np.ndarray | None = None

    def before(self, i: int) -> None:
        # the belief held at tick i, beside q at tick i (as the authors' script records it):
        # taken before this tick's update, which already uses the reading of q_i
        B, c = self.B, self.controller
        self.mu = _belief(c, "mu", B, (2,)).copy()
        self.mu_p = _belief(c, "mu_p", B, (2,)).copy() if self.record else None

    def after(self, i: int, u: Any) -> np.ndarray:
        B, c, t = self.B, self.controller, i * self.dt
        u = np.asarray(u, dtype=float)
        if u.shape != (B, 2):
            u = u.reshape(B, 2)
        q_now = self.plant.q
        dq_now = self.plant.dq
        mu = self.mu
        if self.record:
            q_rec, dq_rec, u_rec, mu_rec, mu_p_rec, f_rec, spe_rec = self.rec
            q_rec[:, i] = q_now
            dq_rec[:, i] = dq_now
            u_rec[:, i] = u
            mu_rec[:, i] = mu
            mu_p_rec[:, i] = self.mu_p
            f_rec[:, i] = _belief(c, "free_energy", B, (), required=False)
            spe_rec[:, i] = _belief(c, "spe", B, (), required=False)
        for acc in self.accs:
            acc.update(t, q_now, dq_now, u, mu)
        if self.callback is not None:
            self.callback(i, t, q_now, dq_now, u, c)
        return u


def _only_trial_readings(i: int, y_q: np.ndarray, y_dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return y_q[0], y_dq[0]


def _run_loop(
    controller: Any, plant: Any, run: _Run, rec: _Record, record: bool, accs: list, callback: Any, bar: Any
) -> None:
    """The ticks of the module docstring's protocol, through the one closed loop."""
    ticks = _Ticks(controller, plant, run, rec, record, accs, callback)
    windows = run.windows

    def periodic(i: int) -> None:
        _every_1024_ticks(plant, i * run.dt + run.dt, bar)

    hooks = Hooks(
        readings=None if run.view is _whole_batch else _only_trial_readings,
        before=ticks.before,
        after=ticks.after,
        blocked=windows.blocked if windows.any_blocked else None,
        periodic=periodic,
    )
    goals = Goals.constant(run.goal, run.goal_velocity)
    u0 = np.zeros((run.batch, 2))
    loop = ClosedLoop(controller, plant, goals, dt=run.dt, hooks=hooks, delay=True, u0=u0)
    loop.run(run.ticks)


def _fast_path(controller: Any, plant: Any, run: _Run, callback: Any, compiled: bool) -> bool:
    """Whether the run can go through the loop's port and tape: MuJoCo's plant with a batch of
    one and no collision (:meth:`MujocoArm2Dof.port`), no per-tick callback, and a controller
    whose step is its fused tick (the u-AIC and the AIC), which the loop then runs inside
    MuJoCo's control callback. ``compiled=False`` keeps the hooks' Python ticks."""
    if not compiled or callback is not None or run.windows.any_blocked or run.batch != 1:
        return False
    if getattr(plant, "port", None) is None or plant.port() is None:
        return False
    compiled_tick = getattr(controller, "compiled_tick", None)
    return compiled_tick is not None and compiled_tick() is not None


def _run_taped(
    controller: Any, plant: Any, run: _Run, rec: _Record, record: bool, accs: list, bar: Any
) -> None:
    """The module docstring's protocol through the loop's tape (no per-tick hook: see
    :func:`_fast_path`); the record and the accumulators are filled from the tape after the
    ticks, with the numbers the hooks would have given them tick by tick."""
    N, dt = run.ticks, run.dt
    tape = Tape.empty(N, 2, True, plant.sensor_noise(N))

    def periodic(i: int) -> None:
        if not np.all(np.isfinite(tape.state[:, i])):
            raise SimulationError(f"the plant state became non-finite by t = {i * dt + dt:.3f} s")
        if bar is not None:
            bar.update(1024)

    goals = Goals.constant(run.goal, run.goal_velocity)
    loop = ClosedLoop(
        controller, plant, goals, dt=dt, hooks=Hooks(periodic=periodic), delay=True, u0=np.zeros(2), tape=tape
    )
    loop.run(N)
    applied = ~np.isfinite(tape.u[: N - 1]).all(axis=1)  # u_k is applied at tick k + 1 (the delay)
    if applied.any():  # the error MujocoArm2Dof.step raises for that torque, at that tick
        k = int(np.argmax(applied))
        check_torque(tape.u[k], "the 2-DOF arm's MJCF", (k + 1) * dt)
    plant.sync(N)
    if record:
        rec.q[0], rec.dq[0], rec.u[0] = tape.state[0], tape.state[1], tape.u
        rec.mu[0], rec.mu_p[0] = tape.mu, tape.mu_p
        rec.free_energy[0], rec.spe[0] = tape.free_energy, tape.spe
    for i in range(N) if accs else ():
        q, dq, u, mu = (
            tape.state[0, i : i + 1],
            tape.state[1, i : i + 1],
            tape.u[i : i + 1],
            tape.mu[i : i + 1],
        )
        for acc in accs:
            acc.update(i * dt, q, dq, u, mu)


def _every_1024_ticks(plant: Any, t: float, bar: Any) -> None:
    """The checks too costly for every tick: a finite plant state, and the progress bar."""
    if not np.all(np.isfinite(plant.q)):
        raise SimulationError(f"the plant state became non-finite by t = {t:.3f} s")
    if bar is not None:
        bar.update(1024)


def _trajectory(rec: _Record, goal_b: np.ndarray, plant: Any, plant_name: str, run: _Run) -> Trajectory:
    out = run.view  # [B, ...] -> [...] for an unbatched run
    windows = run.windows
    return Trajectory(
        t=np.arange(rec.q.shape[1]) * run.dt,
        q=out(rec.q),
        dq=out(rec.dq),
        u=out(rec.u),
        mu=out(rec.mu),
        mu_p=out(rec.mu_p),
        free_energy=out(rec.free_energy),
        spe=out(rec.spe),
        goal=out(goal_b).copy(),
        collision_start=out(windows.start),
        collision_duration=out(windows.duration),
        q_final=out(plant.q.copy()),
        dq_final=out(plant.dq.copy()),
        plant=plant_name,
        dt=float(run.dt),
        T=run.ticks * run.dt,
    )


def simulate(
    controller: Any,
    plant: str | Any = "analytic",
    goal: ArrayLike = (-0.2, 0.3),
    T: float = 10.0,
    dt: float = 1e-3,
    collision: tuple[ArrayLike, ArrayLike] | None = None,
    seed: int = 0,
    record: bool = True,
    progress: bool = False,
    callback: Callable[..., object] | None = None,
    accumulators: Any = None,
    *,
    goal_velocity: ArrayLike | None = None,
    noise_std: ArrayLike = 1e-3,
    params: Arm2DofParams | Sequence[Arm2DofParams] | None = None,
    q0: ArrayLike | None = None,
    trial_ids: ArrayLike | None = None,
    mujoco_mode: str = "path",
    compiled: bool = True,
) -> Trajectory:
    """Run ``controller`` in closed loop on a 2-DOF arm for T seconds.

    Parameters
    ----------
    controller : object with ``reset``, ``step``, ``mu``, ``mu_p`` (and optionally
        ``free_energy``, ``spe``; NaN is recorded when absent), see the module docstring.
    plant : "analytic" (:class:`~factorgraph_ai.sims.arm2dof.Arm2Dof`), "mujoco"
        (:class:`~factorgraph_ai.sims.arm2dof.mujoco_plant.MujocoArm2Dof`), or a plant object
        with ``batch``, ``q``, ``dq``, ``sense()``, ``step(tau, blocked)``.
    goal : [2] (one trial, unbatched) or [B, 2].
    T, dt : run length and tick (s); N = round(T / dt) ticks at t_i = i dt.
    collision : None, or (start, duration) with scalars or [B] arrays (s): trial b is
        blocked during the plant steps with start_b < t_i < start_b + duration_b.
    seed : sensor-noise seed (trial b uses stream ``SeedSequence(seed, spawn_key=(id_b,))``,
        id_b = ``trial_ids[b]``, default b).
    record : keep the per-tick arrays (memory B x N x 2 x 7 float64).
    progress : show a tqdm progress bar.
    callback : called every tick as ``callback(i, t, q, dq, u, controller)`` after the
        controller step, before the plant step (arrays [B, 2]; do not modify them).
    accumulators : an object or a list of objects with ``update(t, q, dq, u, mu)``
        (arrays [B, 2]), e.g. :class:`~factorgraph_ai.sims.metrics.MetricAccumulator`.
    goal_velocity : passed to ``controller.step`` (None by default).
    noise_std : sensor noise standard deviation (0 for exact readings).
    params : :class:`~factorgraph_ai.sims.arm2dof.Arm2DofParams` (default: the paper's arm), or
        one per trial (analytic plant only).
    q0 : start configuration, default [-pi/2, 0] (at rest).
    mujoco_mode : obstacle mode of the MuJoCo plant ("path" or "clamp").
    compiled : let a run of the u-AIC or the AIC on the MuJoCo plant with one trial, no
        collision and no callback tick inside MuJoCo's control callback (the same numbers;
        see sims/loop.py); False keeps the Python ticks.
    """
    goal_b, batched = _goal_batch(goal)
    B = goal_b.shape[0]
    N = _tick_count(T, dt)
    gv = None if goal_velocity is None else np.asarray(goal_velocity, dtype=float)
    windows = CollisionWindows.of(collision, B, dt)
    options = dict(dt=dt, noise_std=noise_std, seed=seed, trial_ids=trial_ids, params=params, q0=q0)
    plant_obj, plant_name = _plant_for(plant, B, mujoco_mode=mujoco_mode, **options)
    if hasattr(plant_obj, "set_goal"):
        plant_obj.set_goal(goal_b)
    accs = _as_list(accumulators)
    view = _whole_batch if batched else _only_trial  # batch arrays [B, ...] -> what the controller sees
    controller.reset(view(plant_obj.q.copy()), view(plant_obj.dq.copy()))
    run = _Run(B, N, dt, view(goal_b), gv, view, windows)
    rec = _Record.empty(B, N if record else 0)
    bar = _progress_bar(N, plant_name, B) if progress else None
    try:
        if _fast_path(controller, plant_obj, run, callback, compiled):
            _run_taped(controller, plant_obj, run, rec, record, accs, bar)
        else:
            _run_loop(controller, plant_obj, run, rec, record, accs, callback, bar)
    finally:
        _close_bar(bar, N)
    return _trajectory(rec, goal_b, plant_obj, plant_name, run)
