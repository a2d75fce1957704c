"""The Panda run loop: one controller tick per millisecond of physics, recorded as arrays.

The tick (same protocol as the 2-DOF runs): at t_k = k h the true state (q_k, q'_k) is
recorded, the sensors are read, y = (q_k, q'_k) + noise; the disturbance script acts
(forces, hold, obstacle); the belief the controller holds is recorded (before this tick's
update, beside q_k: the 2-DOF runs' and the authors' script's convention);
``u_k = controller.step(y_q, y_dq, goal(t_k), goal_velocity(t_k))``; the command is clipped
to the torque limits and held over the next 1 ms of physics.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..loop import ClosedLoop, Goals, Hooks, Tape
from ..mujoco_health import SimulationError
from ..run_scope import offer_run
from .model import N_JOINTS, PandaModel
from .sim import PandaSim

__all__ = ["Experiment", "run"]


@dataclass
class Experiment:
    """What :func:`run` simulates.

    ``reference(t)`` takes an array of times [N] and returns ``(goal [N, 7], goal_velocity
    [N, 7] or None)``; a plain array [7] is a constant set point with zero goal velocity.
    ``disturbance(sim, t)`` is called every tick before the physics step (pushes, holds,
    obstacles); ``setup(sim)`` once after the reset. Noise standard deviations are per joint
    or scalar [rad, rad/s].
    """

    q0: np.ndarray
    reference: Callable | np.ndarray
    T: float = 10.0
    name: str = "panda"
    dq0: np.ndarray | None = None
    model: PandaModel | str | os.PathLike = "builtin"
    noise_q: float | np.ndarray = 0.0
    noise_dq: float | np.ndarray = 0.0
    disturbance: Callable | None = None
    setup: Callable | None = None
    info: dict = field(default_factory=dict)

    def references(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        if callable(self.reference):
            goal, goal_v = self.reference(t)
            goal = np.broadcast_to(np.asarray(goal, float), (len(t), N_JOINTS))
            goal_v = (
                None if goal_v is None else np.broadcast_to(np.asarray(goal_v, float), (len(t), N_JOINTS))
            )
            return goal, goal_v
        goal = np.broadcast_to(np.asarray(self.reference, float), (len(t), N_JOINTS))
        return goal, np.zeros_like(goal)


def run(
    controller: Any,
    experiment: Experiment,
    T: float | None = None,
    seed: int | None = 0,
    *,
    sim: PandaSim | None = None,
    monitor: bool = True,
    compiled: bool = True,
) -> dict:
    """Drive ``controller`` through ``experiment`` for ``T`` seconds (default ``experiment.T``).

    The controller follows the interface ``reset(q0, dq0)``, ``u = step(y_q, y_dq, goal,
    goal_velocity=None)``, attributes ``mu``, ``mu_p``, ``free_energy``, ``spe``; a controller
    with ``uses_velocity_reference = False`` gets ``goal_velocity=None``. ``monitor=False`` skips
    reading ``free_energy`` and ``spe`` each tick (they are NaN in the result): for controllers
    that compute them on demand this is most of the cost of recording. ``sim`` reuses a
    simulator (it is reset; the experiment's model is then ignored).

    Without a disturbance script, the u-AIC and the AIC (the controllers whose step is their
    fused tick) run inside MuJoCo's control callback at the physics' own speed, with the same
    numbers (:class:`~factorgraph_ai.sims.loop.ClosedLoop`'s compiled path); ``compiled=False``
    keeps the Python loop (the reference the tests compare it with).

    Returns a dict of arrays, one row per tick: ``t`` [N], ``q``, ``dq`` (true state at t_k),
    ``y_q``, ``y_dq`` (readings), ``u`` (commanded), ``tau`` (applied after clipping),
    ``clipped`` (bool), ``mu``, ``mu_p``, ``reference``, ``reference_velocity``,
    ``free_energy``, ``spe`` [N], ``force`` [N, 6] and ``force_body`` [N] (-1: none),
    ``hold_active`` [N, 7], ``hold_target`` [N, 7], ``obstacle_enabled`` [N],
    ``obstacle_pos`` [N, 3], ``obstacle_size`` [N, 3]; plus ``time_at_limit_s`` [7],
    ``dt``, ``joint_names``, ``torque_limits``, ``name``, ``seed``, and ``belief_std`` [7] (the
    position belief's Laplace standard deviation at the end; NaN without a generative model).
    """
    exp = experiment
    T = exp.T if T is None else float(T)
    sim = _prepare_sim(sim, exp, seed)
    N = int(round(T / sim.dt))
    _reset(sim, controller, exp)
    t = np.arange(N) * sim.dt
    goal, goal_v = exp.references(t)
    # a controller without a velocity reference (the AIC) is given goal_velocity=None
    passed_v = goal_v if getattr(controller, "uses_velocity_reference", True) else None
    goals = Goals.arrays(goal, passed_v)
    tape = _tick_loop(sim, controller, exp.disturbance, goals, N, monitor, compiled)
    _check_finite(tape.u, exp.name, sim.dt)
    sim.check_health()  # MuJoCo's instability counters, read once after the loop
    traj = {**_trajectory(sim, exp, seed, t, tape, goal, goal_v), **_expand_events(sim, N)}
    traj["belief_std"] = _belief_std(controller, sim.n)
    offer_run(traj)  # a command's --video / --save of a study takes its first run
    return traj


def _belief_std(controller: Any, n: int) -> np.ndarray:
    """Each joint's position-belief standard deviation from the controller's Laplace covariance,
    at the end of the run; NaN for controllers without a generative model (the baselines)."""
    position_std = getattr(controller, "position_std", None)
    return np.full(n, np.nan) if position_std is None else np.asarray(position_std(), float)


def _prepare_sim(sim: PandaSim | None, exp: Experiment, seed: int | None) -> PandaSim:
    """A new simulator of the experiment's model, or ``sim`` with the experiment's noise and ``seed``."""
    if sim is None:
        return PandaSim(exp.model, noise_q=exp.noise_q, noise_dq=exp.noise_dq, seed=seed)
    sim.noise_q[:] = exp.noise_q
    sim.noise_dq[:] = exp.noise_dq
    sim.rng = np.random.default_rng(seed)
    return sim


def _reset(sim: PandaSim, controller: Any, exp: Experiment) -> None:
    """Simulator and controller to the experiment's start (q0, dq0), then its set-up."""
    q0 = np.asarray(exp.q0, float)
    dq0 = np.zeros(sim.n) if exp.dq0 is None else np.asarray(exp.dq0, float)
    sim.reset(q0, dq0)
    if exp.setup is not None:
        exp.setup(sim)
    controller.reset(q0.copy(), dq0.copy())


def _tick_loop(
    sim: PandaSim,
    controller: Any,
    disturb: Callable | None,
    goals: Goals,
    N: int,
    monitor: bool,
    compiled: bool = True,
) -> Tape:
    """Run the ticks through the one closed loop, each written into the loop's tape.

    The fast path (the benchmark's subject): preallocated rows written by the loop itself, views
    of MuJoCo's qpos/qvel/ctrl (:meth:`PandaSim.port`), the run's noise drawn in one call, and no
    per-tick clipping in Python; the applied torque and the time at the limit are computed from
    the commands after the loop. ``disturb(sim, t)`` runs with the sim's tick set (its events
    are logged by tick)."""
    noise = sim.sensor_noise(N) if sim.port() is not None else None  # else sim.sense() draws it
    tape = Tape.empty(N, sim.n, monitor, noise)
    hooks = Hooks()
    if disturb is not None:
        dt = sim.dt

        def disturbance(k: int) -> None:
            sim.tick = k
            disturb(sim, k * dt)

        hooks.disturbance = disturbance
    counted = sim.time_at_limit.copy()
    ClosedLoop(controller, sim, goals, dt=sim.dt, hooks=hooks, tape=tape, compiled=compiled).run(N)
    sim.time_at_limit[:] = counted  # counted from the commands after the run, on either path
    sim.tick = N
    return tape


def _check_finite(U: np.ndarray, name: str, dt: float) -> None:
    """Stop with the first tick whose commanded torque is not finite."""
    if not np.all(np.isfinite(U)):
        bad = int(np.argmax(~np.isfinite(U).all(axis=1)))
        raise SimulationError(
            f"{name}: the controller returned a non-finite torque at tick {bad} "
            f"(t = {bad * dt:.3f} s): {U[bad]}"
        )


def _trajectory(
    sim: PandaSim,
    exp: Experiment,
    seed: int | None,
    t: np.ndarray,
    tape: Tape,
    goal: np.ndarray,
    goal_v: np.ndarray | None,
) -> dict:
    """The recorded run as run()'s dict; the applied torque and the time at the limit come from
    the commands here, once, instead of per tick."""
    lim, dt = sim.torque_limits, sim.dt
    U, N = tape.u, len(tape.u)
    clipped = np.abs(U) > lim
    sim.time_at_limit += clipped.sum(axis=0) * dt
    return {
        "name": exp.name,
        "seed": seed,
        "dt": dt,
        "t": t,
        "q": tape.state[0],  # contiguous rows of the tape: no copies
        "dq": tape.state[1],
        "y_q": tape.reading[0],
        "y_dq": tape.reading[1],
        "u": U,
        "tau": np.clip(U, -lim, lim),
        "clipped": clipped,
        "mu": tape.mu,
        "mu_p": tape.mu_p,
        "reference": np.array(goal),
        "reference_velocity": np.zeros(U.shape) if goal_v is None else np.array(goal_v),
        "free_energy": np.full(N, np.nan) if tape.free_energy is None else tape.free_energy,
        "spe": np.full(N, np.nan) if tape.spe is None else tape.spe,
        "time_at_limit_s": sim.time_at_limit.copy(),
        "joint_names": list(sim.panda.joint_names),
        "torque_limits": lim.copy(),
    }


def _expand_events(sim: PandaSim, N: int) -> dict:
    """Per-tick arrays from the simulator's event log (an event at tick k holds until the next
    event of its kind)."""
    n = sim.n
    out = {
        "force": np.zeros((N, 6)),
        "force_body": np.full(N, -1),
        "hold_active": np.zeros((N, n), bool),
        "hold_target": np.full((N, n), np.nan),
        "obstacle_enabled": np.zeros(N, bool),
        "obstacle_pos": np.zeros((N, 3)),
        "obstacle_size": np.zeros((N, 3)),
    }
    fields = {
        "force": ("force_body", "force"),
        "hold": ("hold_active", "hold_target"),
        "obstacle": ("obstacle_enabled", "obstacle_pos", "obstacle_size"),
    }
    for kind, names in fields.items():
        evs = [(min(max(k, 0), N), payload) for k, knd, payload in sim.events if knd == kind]
        for j, (k, payload) in enumerate(evs):
            end = evs[j + 1][0] if j + 1 < len(evs) else N
            if end > k:
                for name, value in zip(names, payload):
                    out[name][k:end] = value
    return out
