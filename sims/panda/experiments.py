"""The experiments of the paper's "7-DOF Panda arm" section, in simulation.

Each function runs one controller (anything with the controller interface of
:func:`factorgraph_ai.sims.panda.run`) and returns ``(trajectory, metrics)``; the matching
``*_experiment`` function returns the :class:`~factorgraph_ai.sims.panda.Experiment` alone.

1. :func:`tracking`: around the base pose [0.5, 0.1, 0, -1.501, 0, 1.8675, 0] rad the chosen
   joints follow q_ref = 0.3 cos(t), q'_ref = -0.3 sin(t) (the others hold the base pose). The
   run starts on the reference (q0 = q_ref(0), at rest). Metrics, per joint [7]:
   ``rmse_after_4s`` (rad; RMS of q - q_ref over t >= 4 s, the window the paper plots),
   ``peak_torque`` (N m; max |commanded torque| over the run) and ``rms_jerk`` (N m/s; the
   RMS over the run of the finite-difference rate of the commanded torque,
   (u_k - u_{k-1}) / h: how jerky the command is, so it grows with amplified sensor noise).
2. :func:`interaction`: the arm holds its start pose while a scripted person pushes a link
   (a horizontal force through ``xfrc_applied``, perpendicular to the arm's vertical plane,
   with 0.15 s ramps), then pulls it (the opposite force), then moves the arm to a displaced
   pose (joint 3 + 0.3 rad by default) over 0.5 s and holds it there (stiff joint
   constraints on all joints), then lets go. Metrics per joint [7]: ``overshoot_rad`` (after
   the release, the largest excursion past the set point on the side opposite to the hold
   displacement; for a joint held without displacement, opposite to its deviation at the
   release; 0 if it never crosses), ``peak_torque_hold`` (max |commanded torque| from the
   start of the hold ramp to the release), ``time_at_limit_s`` (time the command was beyond
   the torque limit, over the run); also ``deviation_push_rad`` / ``deviation_pull_rad``
   (max |q - q_set| during each force window) and ``final_error_rad``.
3. :func:`collision`: a step reach (joint 1 by -0.8 rad, joints 2 and 4 by 0.1 and 0.2 rad)
   with a box post in the swept path of the forearm, present from ``obstacle_window[0]``
   and removed at ``obstacle_window[1]``. Metrics as Table I: ``e_ss`` (mean over joints of
   |q_g - q(T)|, and ``e_ss_per_joint``), ``settling_time_s`` and ``overshoot_pct``
   (``stepinfo`` with a 0.5 % band on the most-moved joint, via
   :func:`factorgraph_ai.sims.metrics.step_response_info`), ``t_s`` (settling time minus the
   obstacle's appearance, T - t_c if never settled), ``rmse_belief`` (mean over joints of the
   RMS of q - mu), plus ``contact_time_s`` / ``first_contact_s`` (to check the obstacle was hit)
   and ``time_at_limit_s`` [7].

Sensor noise defaults: 1e-4 rad on positions and 2e-3 rad/s on velocities (an assumption of
this reproduction: encoder-grade positions, a filtered velocity estimate).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..metrics import SETTLING_THRESHOLD, step_response_info
from .model import TRACKING_BASE_POSE, PandaModel, load_panda
from .run import Experiment, run
from .sim import PandaSim

__all__ = [
    "NOISE_Q",
    "NOISE_DQ",
    "tracking",
    "tracking_experiment",
    "interaction",
    "interaction_experiment",
    "collision",
    "collision_experiment",
    "InteractionScript",
    "CollisionScript",
]

NOISE_Q = 1e-4
NOISE_DQ = 2e-3


def _joint_mask(joints: int | Sequence[int]) -> np.ndarray:
    joints = tuple(np.atleast_1d(joints).tolist())
    if not joints or any(j not in range(1, 8) for j in joints):
        raise ValueError(f"joints are numbered 1..7, got {joints}")
    mask = np.zeros(7)
    mask[[j - 1 for j in joints]] = 1.0
    return mask


def _per_joint(base: np.ndarray | None, column: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """[N, 7]: base[j] + column * mask[j] (or column * mask[j] without a base), joint by joint.

    The numbers of ``base + column[:, None] * mask``, a column at a time: numpy's broadcast over
    a row of 7 runs its inner loop 7 long, 5000 times for a 5 s run (0.33 ms against 0.08 ms
    for the tracking reference, issue 23)."""
    out = np.empty((len(column), len(mask)))
    for j, m in enumerate(mask):
        if base is None:
            np.multiply(column, m, out=out[:, j])
        else:
            np.add(base[j], column * m, out=out[:, j])
    return out


def _smoothstep(s: float | np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


# --------------------------------------------------------------------------- 1. tracking


def tracking_experiment(
    joints: int | Sequence[int] = (1,),
    T: float = 4.0 + 2.0 * np.pi,
    amplitude: float = 0.3,
    frequency: float = 1.0,
    base_pose: Sequence[float] | np.ndarray = TRACKING_BASE_POSE,
    noise_q: float | np.ndarray = NOISE_Q,
    noise_dq: float | np.ndarray = NOISE_DQ,
    model: PandaModel | str | os.PathLike = "builtin",
) -> Experiment:
    """Sinusoidal reference q_ref = base + A cos(w t) on ``joints`` (1-based), q'_ref = -A w sin(w t)."""
    mask = _joint_mask(joints)
    base = np.asarray(base_pose, float)

    def reference(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, float)
        wave, slope = amplitude * np.cos(frequency * t), -amplitude * frequency * np.sin(frequency * t)
        return _per_joint(base, wave, mask), _per_joint(None, slope, mask)

    q0 = base + amplitude * mask
    return Experiment(
        q0=q0,
        reference=reference,
        T=T,
        name=f"tracking joints {tuple(np.flatnonzero(mask) + 1)}",
        model=model,
        noise_q=noise_q,
        noise_dq=noise_dq,
        info=dict(joints=tuple(np.flatnonzero(mask) + 1), amplitude=amplitude, frequency=frequency),
    )


def tracking(
    controller: Any,
    joints: int | Sequence[int] = (1,),
    T: float = 4.0 + 2.0 * np.pi,
    seed: int | None = 0,
    **kwargs: Any,
) -> tuple[dict, dict]:
    """Run the tracking experiment; returns (trajectory, metrics). See the module docstring."""
    exp = tracking_experiment(joints, T, **kwargs)
    traj = run(controller, exp, seed=seed)
    return traj, tracking_metrics(traj)


def tracking_metrics(traj: dict, after: float = 4.0) -> dict:
    t, q, ref, u, dt = traj["t"], traj["q"], traj["reference"], traj["u"], traj["dt"]
    sel = t >= after
    if not sel.any():
        raise ValueError(f"the run ends at {t[-1] + dt:.2f} s, before the {after} s the RMSE starts at")
    return {
        "rmse_after_4s": np.sqrt(np.mean((q[sel] - ref[sel]) ** 2, axis=0)),
        "peak_torque": np.max(np.abs(u), axis=0),
        "rms_jerk": _rms_rate(u, dt),
        "rmse_belief": np.sqrt(np.mean((q - traj["mu"]) ** 2, axis=0)),
        "time_at_limit_s": traj["time_at_limit_s"],
    }


def _rms_rate(u: np.ndarray, dt: float) -> np.ndarray:
    """RMS of the finite-difference rate of change (u_k - u_{k-1}) / dt, per column."""
    if len(u) < 2:
        return np.zeros(u.shape[1])
    return np.sqrt(np.mean((np.diff(u, axis=0) / dt) ** 2, axis=0))


# --------------------------------------------------------------------------- 2. interaction


class InteractionScript:
    """The scripted person of :func:`interaction`: push, pull, move-and-hold, let go.

    Called every tick by :func:`~factorgraph_ai.sims.panda.run` with (sim, t). Forces ramp up
    and down over ``ramp`` seconds at each end of their windows; the hold target moves from
    the pose at the start of the hold to ``q_set + hold_offset`` over ``hold_ramp`` seconds.
    """

    def __init__(
        self,
        q_set: Sequence[float] | np.ndarray,
        link: int | str = 5,
        force: Sequence[float] | np.ndarray = (0.0, 20.0, 0.0),
        push: tuple[float, float] = (1.0, 2.5),
        pull: tuple[float, float] = (3.5, 5.0),
        hold: tuple[float, float] = (6.5, 10.0),
        hold_offset: Sequence[float] | np.ndarray = (0, 0, 0.3, 0, 0, 0, 0),
        hold_ramp: float = 0.5,
        ramp: float = 0.15,
    ) -> None:
        self.q_set = np.asarray(q_set, float)
        self.link, self.force = link, np.asarray(force, float)
        self.push, self.pull, self.hold = tuple(push), tuple(pull), tuple(hold)
        self.hold_offset = np.asarray(hold_offset, float)
        self.hold_ramp, self.ramp = float(hold_ramp), float(ramp)
        self._last_scale = 0.0
        self._hold_start = None
        self._hold_done = False
        self._released = False

    def reset(self) -> None:
        self._last_scale, self._hold_start, self._hold_done, self._released = 0.0, None, False, False

    def force_scale(self, t: float) -> float:
        """+1 pushing, -1 pulling, ramps in between, 0 otherwise."""
        for sign, (a, b) in ((1.0, self.push), (-1.0, self.pull)):
            if a <= t < b:
                r = min(self.ramp, 0.5 * (b - a))
                return sign * float(_smoothstep(min(t - a, b - t) / r)) if r > 0 else sign
        return 0.0

    def __call__(self, sim: PandaSim, t: float) -> None:
        scale = self.force_scale(t)
        if scale != self._last_scale:
            if scale == 0.0:
                sim.clear_forces()
            else:
                sim.apply_force(self.link, scale * self.force)
            self._last_scale = scale
        h0, h1 = self.hold
        if h0 <= t < h1:
            if self._hold_start is None:
                self._hold_start = sim.data.qpos[sim.panda.qpos_adr].copy()
            if not self._hold_done:
                s = 1.0 if self.hold_ramp <= 0 else float(_smoothstep((t - h0) / self.hold_ramp))
                target = self._hold_start + s * (self.q_set + self.hold_offset - self._hold_start)
                sim.hold(target)
                self._hold_done = s >= 1.0
        elif t >= h1 and self._hold_start is not None and not self._released:
            sim.release()
            self._released = True


def _scripted(
    name: str,
    q0: np.ndarray,
    reference: np.ndarray,
    T: float,
    model: Any,
    noise_q: Any,
    noise_dq: Any,
    script: Any,
    info: dict,
) -> Experiment:
    """An experiment driven by a disturbance script, which is reset with the run (so one
    Experiment can be run again) and is kept in ``info["script"]``."""

    def setup(sim: PandaSim) -> None:
        script.reset()

    return Experiment(
        q0=q0,
        reference=reference,
        T=T,
        name=name,
        model=model,
        noise_q=noise_q,
        noise_dq=noise_dq,
        disturbance=script,
        setup=setup,
        info=dict(script=script, **info),
    )


def interaction_experiment(
    q_set: Sequence[float] | np.ndarray = TRACKING_BASE_POSE,
    T: float = 15.0,
    link: int | str = 5,
    force_newton: float = 20.0,
    force: Sequence[float] | np.ndarray | None = None,
    push: tuple[float, float] = (1.0, 2.5),
    pull: tuple[float, float] = (3.5, 5.0),
    hold: tuple[float, float] = (6.5, 10.0),
    hold_offset: Sequence[float] | np.ndarray = (0, 0, 0.3, 0, 0, 0, 0),
    hold_ramp: float = 0.5,
    noise_q: float | np.ndarray = NOISE_Q,
    noise_dq: float | np.ndarray = NOISE_DQ,
    model: PandaModel | str | os.PathLike = "builtin",
) -> Experiment:
    """Hold ``q_set``; push/pull ``link`` with ``force`` (world frame, N; default ``force_newton``
    horizontally, perpendicular to the arm's vertical plane); hold at ``q_set + hold_offset``."""
    q_set = np.asarray(q_set, float)
    if force is None:  # horizontal, perpendicular to the vertical plane of the arm (joint 1 angle)
        force = force_newton * np.array([-np.sin(q_set[0]), np.cos(q_set[0]), 0.0])
    script = InteractionScript(q_set, link, force, push, pull, hold, hold_offset, hold_ramp)
    return _scripted(
        "interaction",
        q_set,
        q_set,
        T,
        model,
        noise_q,
        noise_dq,
        script,
        info=dict(
            push=tuple(push),
            pull=tuple(pull),
            hold=tuple(hold),
            hold_offset=np.asarray(hold_offset, float),
            force=np.asarray(force, float),
            link=link,
        ),
    )


def interaction(controller: Any, T: float = 15.0, seed: int | None = 0, **kwargs: Any) -> tuple[dict, dict]:
    """Run the interaction experiment; returns (trajectory, metrics). See the module docstring."""
    exp = interaction_experiment(T=T, **kwargs)
    traj = run(controller, exp, seed=seed)
    return traj, interaction_metrics(traj, exp)


def interaction_metrics(traj: dict, exp: Experiment) -> dict:
    t, q, u = traj["t"], traj["q"], traj["u"]
    q_set = np.asarray(exp.q0, float)
    info = exp.info
    h0, h1 = info["hold"]
    dev = q - q_set
    after = t >= h1
    in_hold = (t >= h0) & (t < h1)
    overshoot = np.zeros(7)
    if after.any():
        k_release = int(np.argmax(after))
        offset = info["hold_offset"]
        side = np.where(offset != 0, np.sign(offset), np.sign(dev[k_release]))
        past = -side * dev[after]  # positive = beyond the set point, opposite to the hold side
        overshoot = np.where(side != 0, np.maximum(past.max(axis=0), 0.0), np.abs(dev[after]).max(axis=0))

    def window_max(a: float, b: float) -> np.ndarray:
        sel = (t >= a) & (t < b)
        return np.abs(dev[sel]).max(axis=0) if sel.any() else np.zeros(7)

    return {
        "overshoot_rad": overshoot,
        "peak_torque_hold": np.abs(u[in_hold]).max(axis=0) if in_hold.any() else np.zeros(7),
        "time_at_limit_s": traj["time_at_limit_s"],
        "deviation_push_rad": window_max(*info["push"]),
        "deviation_pull_rad": window_max(*info["pull"]),
        "final_error_rad": np.abs(dev[-1]),
        "rms_jerk": _rms_rate(u, traj["dt"]),
        "rmse_belief": np.sqrt(np.mean((q - traj["mu"]) ** 2, axis=0)),
    }


# --------------------------------------------------------------------------- 3. collision


class CollisionScript:
    """Switches the obstacle on at ``window[0]`` and off at ``window[1]``; records contacts."""

    def __init__(
        self,
        pos: Sequence[float] | np.ndarray,
        size: Sequence[float] | np.ndarray,
        window: tuple[float, float],
    ) -> None:
        self.pos, self.size = np.asarray(pos, float), np.asarray(size, float)
        self.window = tuple(window)
        self.reset()

    def reset(self) -> None:
        self._state: bool | None = None  # obstacle enabled at the last tick (None: not yet set)
        self.contact_ticks: list[int] = []

    def __call__(self, sim: PandaSim, t: float) -> None:
        on = self.window[0] <= t < self.window[1]
        if on != self._state:
            sim.set_obstacle(self.pos, self.size, enabled=on)
            self._state = on
        if on and sim.data.ncon:
            self.contact_ticks.append(sim.tick)


def obstacle_in_path(
    q_start: Sequence[float] | np.ndarray,
    goal: Sequence[float] | np.ndarray,
    fraction: float = 0.45,
    size: Sequence[float] | np.ndarray = (0.04, 0.04, 0.3),
    model: PandaModel | str | os.PathLike = "builtin",
) -> tuple[np.ndarray, np.ndarray]:
    """A box post centred on the wrist's path, ``fraction`` of the way from ``q_start`` to ``goal``
    in joint space; its height spans the forearm and the wrist."""
    sim = PandaSim(model if not isinstance(model, str) else load_panda(model))
    q_mid = np.asarray(q_start, float) + fraction * (np.asarray(goal, float) - np.asarray(q_start, float))
    sim.reset(q_mid)
    wrist = sim.data.xpos[sim.panda.link_body(6)].copy()
    return wrist, np.asarray(size, float)


def collision_experiment(
    q_start: Sequence[float] | np.ndarray = TRACKING_BASE_POSE,
    delta: Sequence[float] | np.ndarray = (-0.8, 0.1, 0.0, 0.2, 0.0, 0.0, 0.0),
    T: float = 10.0,
    obstacle_window: tuple[float, float] = (0.0, 3.0),
    obstacle_pos: Sequence[float] | np.ndarray | None = None,
    obstacle_size: Sequence[float] | np.ndarray = (0.04, 0.04, 0.3),
    obstacle_fraction: float = 0.45,
    noise_q: float | np.ndarray = NOISE_Q,
    noise_dq: float | np.ndarray = NOISE_DQ,
    model: PandaModel | str | os.PathLike = "builtin",
) -> Experiment:
    """Step reach from ``q_start`` to ``q_start + delta``, a post in the way during ``obstacle_window``."""
    q_start = np.asarray(q_start, float)
    goal = q_start + np.asarray(delta, float)
    if obstacle_pos is None:
        obstacle_pos, _ = obstacle_in_path(q_start, goal, obstacle_fraction, obstacle_size, model)
    script = CollisionScript(obstacle_pos, obstacle_size, obstacle_window)
    return _scripted(
        "collision",
        q_start,
        goal,
        T,
        model,
        noise_q,
        noise_dq,
        script,
        info=dict(
            goal=goal,
            obstacle_window=tuple(obstacle_window),
            obstacle_pos=np.asarray(obstacle_pos, float),
            obstacle_size=np.asarray(obstacle_size, float),
        ),
    )


def collision(controller: Any, T: float = 10.0, seed: int | None = 0, **kwargs: Any) -> tuple[dict, dict]:
    """Run the collision experiment; returns (trajectory, metrics). See the module docstring."""
    exp = collision_experiment(T=T, **kwargs)
    traj = run(controller, exp, seed=seed)
    return traj, collision_metrics(traj, exp)


def collision_metrics(traj: dict, exp: Experiment, threshold: float = SETTLING_THRESHOLD) -> dict:
    t, q, dt = traj["t"], traj["q"], traj["dt"]
    goal = exp.info["goal"]
    T = t[-1] + dt
    j = int(np.argmax(np.abs(goal - q[0])))
    overshoots, settles = step_response_info(
        t, (q[:, j] - q[0, j])[None], np.array([goal[j] - q[0, j]]), threshold
    )
    overshoot, settle = float(overshoots[0]), float(settles[0])
    t_c = float(exp.info["obstacle_window"][0])
    settled = np.isfinite(settle)
    contacts = np.asarray(exp.info["script"].contact_ticks)
    e = np.abs(goal - q[-1])
    return {
        "e_ss": float(e.mean()),
        "e_ss_per_joint": e,
        "joint": j + 1,
        "overshoot_pct": overshoot,
        "settling_time_s": settle,
        "t_s": settle - t_c if settled else T - t_c,
        "settled": bool(settled),
        "rmse_belief": float(np.mean(np.sqrt(np.mean((q - traj["mu"]) ** 2, axis=0)))),
        "contact_time_s": contacts.size * dt,
        "first_contact_s": float(contacts[0] * dt) if contacts.size else float("nan"),
        "peak_torque": np.max(np.abs(traj["u"]), axis=0),
        "time_at_limit_s": traj["time_at_limit_s"],
    }
