"""The Panda simulator: noisy joint sensors, clipped torques, pushes, holds and an obstacle."""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from ..mujoco_health import CHECK_EVERY, check_torque, check_warnings
from ..plant import MujocoPort
from .model import (
    CONTROL_DT,
    N_JOINTS,
    OBSTACLE_RGBA,
    TRACKING_BASE_POSE,
    PandaModel,
    load_panda,
)

__all__ = ["PandaSim"]


class PandaSim:
    """One simulated Panda: ``reset``, ``sense``, ``step`` once per 1 ms control tick (a
    :class:`~factorgraph_ai.sims.plant.Plant` with ``batch`` None: arrays [7]).

    The loop's fast path: :meth:`port` (views of MuJoCo's joint memory and ``mj_step`` with the
    model's substeps) and :meth:`sensor_noise` (a run's noise drawn in one call).

    Disturbances: ``apply_force`` (a force/torque on a link's centre of mass through
    ``xfrc_applied``, kept until changed), ``hold``/``release`` (joint equality constraints
    pinning joints at given angles: someone holding the arm at a displaced pose), and
    ``set_obstacle`` (a box that collides with the arm while enabled).
    Every change is logged with its tick in ``events`` so that :func:`run` can return the
    forces, holds and obstacle states per tick without recording them every tick.
    """

    def __init__(
        self,
        model: PandaModel | str | os.PathLike = "builtin",
        *,
        noise_q: float | np.ndarray = 0.0,
        noise_dq: float | np.ndarray = 0.0,
        seed: int | None = None,
        control_dt: float = CONTROL_DT,
    ) -> None:
        self.panda = model if isinstance(model, PandaModel) else load_panda(model)
        if abs(control_dt - CONTROL_DT) > 1e-12:
            raise ValueError("the Panda experiments run the controller at 1 kHz: control_dt must be 1e-3")
        self.model = _copy_model(self.panda.model)
        self.data = mujoco.MjData(self.model)
        self.dt = CONTROL_DT
        self.n = self.panda.n_joints
        self.noise_q = np.broadcast_to(np.asarray(noise_q, float), (self.n,)).copy()
        self.noise_dq = np.broadcast_to(np.asarray(noise_dq, float), (self.n,)).copy()
        self.rng = np.random.default_rng(seed)
        self.torque_limits = self.panda.torque_limits.copy()
        self._neg_limits = -self.torque_limits
        self._qadr, self._dadr = self.panda.qpos_adr, self.panda.dof_adr
        # fast paths: contiguous addresses become slices (views) instead of fancy indexing
        self._qsl = _as_slice(self._qadr)
        self._dsl = _as_slice(self._dadr)
        self._asl = _as_slice(self.panda.actuator_ids)
        self._nsub = self.panda.n_substeps
        self.batch: int | None = None  # one robot: its arrays are [n]
        self.reset(TRACKING_BASE_POSE if self.n == N_JOINTS else np.zeros(self.n))

    # ---- state
    def reset(
        self, q0: Sequence[float] | np.ndarray, dq0: Sequence[float] | np.ndarray | None = None
    ) -> None:
        """Back to t = 0 at (q0, dq0): no forces, no hold, obstacle off, counters cleared."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qadr] = np.asarray(q0, float)
        self.data.qvel[self._dadr] = 0.0 if dq0 is None else np.asarray(dq0, float)
        self.tick = 0
        self.time_at_limit = np.zeros(self.n)
        self.events: list[tuple[int, str, tuple[Any, ...]]] = []  # (tick, kind, payload)
        self.force_body = -1
        self.force = np.zeros(6)
        self.held = np.zeros(self.n, bool)
        self.hold_target = np.full(self.n, np.nan)
        self.obstacle_enabled = False
        self._obstacle_size = np.array(self.model.geom_size[self.panda.obstacle_geom])
        self.set_obstacle(enabled=False)  # logs the initial obstacle state at tick 0
        mujoco.mj_forward(self.model, self.data)

    @property
    def t(self) -> float:
        return self.tick * self.dt

    @property
    def time(self) -> float:
        """Simulated seconds since the reset (the Plant interface's name for ``t``)."""
        return self.t

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self._qadr].copy()

    @property
    def dq(self) -> np.ndarray:
        return self.data.qvel[self._dadr].copy()

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint position and velocity readings with this sim's Gaussian noise (one 1 kHz sample)."""
        y_q = self.data.qpos[self._qsl] + self.noise_q * self.rng.standard_normal(self.n)
        y_dq = self.data.qvel[self._dsl] + self.noise_dq * self.rng.standard_normal(self.n)
        return y_q, y_dq

    def sensor_noise(self, ticks: int) -> np.ndarray:
        """Every tick's sensor noise [ticks, 2, n] (position, velocity) for a run, drawn in one
        call from this sim's generator: the numbers :meth:`sense` would add tick by tick."""
        noise = self.rng.standard_normal((ticks, 2, self.n))
        noise *= np.stack([self.noise_q, self.noise_dq])  # one pass: the same products as two
        return noise

    def port(self) -> MujocoPort | None:
        """Views of the joints' qpos, qvel and ctrl and one control period of ``mj_step`` (with
        the model's substeps), for the loop's fast path; None when the joints' addresses are
        not contiguous (the loop then calls :meth:`sense` and :meth:`step`).

        Through the port the command is not clipped here: MuJoCo clamps ctrl to ctrlrange
        (set to the torque limits at load), which is exactly :meth:`step`'s clip; the caller
        counts the time at the limit from its commands."""
        if not all(isinstance(s, slice) for s in (self._qsl, self._dsl, self._asl)):
            return None
        d = self.data
        advance = functools.partial(mujoco.mj_step, self.model, d, self._nsub)  # a C call, no Python frame
        addresses = (self._qadr, self._dadr, self.panda.actuator_ids)
        return MujocoPort(
            d.qpos[self._qsl], d.qvel[self._dsl], d.ctrl[self._asl], advance,
            model=self.model, data=d, addresses=addresses, substeps=self._nsub,
        )  # fmt: skip

    def coast(self, ticks: int) -> None:
        """``ticks`` control periods with the controls as they are, in one ``mj_step(m, d, nstep)``
        call: MuJoCo alone, the limit `fgai bench panda` measures a closed loop against."""
        mujoco.mj_step(self.model, self.data, int(ticks) * self._nsub)

    def contacts(self) -> int:
        """The number of active contacts after the last step."""
        return int(self.data.ncon)

    def step(self, tau: Sequence[float] | np.ndarray, blocked: ArrayLike | None = None) -> np.ndarray:
        """Apply ``tau`` (clipped to the torque limits) for one 1 ms control period.

        Returns the applied torque; ``time_at_limit`` [7] accumulates, per joint, the time the
        command was beyond its limit. ``blocked`` must be None or false: the Panda's obstacle is
        a body in the scene (:meth:`set_obstacle`), not a freeze.
        """
        if blocked is not None and np.any(blocked):
            raise ValueError("the Panda cannot be blocked: place an obstacle with set_obstacle()")
        u = np.asarray(tau, float)
        check_torque(u, self.panda.source, self.t)  # the one finiteness check per tick
        applied = np.minimum(np.maximum(u, self._neg_limits), self.torque_limits)
        over = np.abs(u) > self.torque_limits
        if over.any():
            self.time_at_limit += over * self.dt
        self.data.ctrl[self._asl] = applied
        mujoco.mj_step(self.model, self.data, self._nsub)
        self.tick += 1
        if not self.tick % CHECK_EVERY:
            self.check_health()
        return applied

    def check_health(self) -> None:
        """Raise SimulationError if MuJoCo counted an instability so far (see sims/mujoco_health)."""
        check_warnings(self.data, f"the Panda model '{self.panda.source}'", self.t)

    # ---- disturbances
    def apply_force(
        self,
        link: int | str,
        force: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        torque: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        point: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Push on ``link`` (1..7 or a body name) with a world-frame force [N] (and torque [N m]).

        The force acts at the link's centre of mass, or at the world point ``point`` (its moment
        about the centre of mass is added to the torque, for the current pose). Stays applied
        until the next call or ``clear_forces``; only one link is pushed at a time.
        """
        bid = self.panda.link_body(link)
        f = np.asarray(force, float)
        tq = np.asarray(torque, float).copy()
        if point is not None:
            tq += np.cross(np.asarray(point, float) - self.data.xipos[bid], f)
        if self.force_body >= 0 and self.force_body != bid:
            self.data.xfrc_applied[self.force_body] = 0.0
        self.data.xfrc_applied[bid, :3] = f
        self.data.xfrc_applied[bid, 3:] = tq
        self.force_body = bid
        self.force = np.concatenate([f, tq])
        self.events.append((self.tick, "force", (bid, self.force.copy())))

    def clear_forces(self) -> None:
        if self.force_body >= 0:
            self.data.xfrc_applied[self.force_body] = 0.0
            self.events.append((self.tick, "force", (-1, np.zeros(6))))
        self.force_body = -1
        self.force = np.zeros(6)

    def hold(
        self,
        q_target: Sequence[float] | np.ndarray,
        joints: int | Sequence[int] | None = None,
        timeconst: float | None = None,
    ) -> None:
        """Pin ``joints`` (indices 0..6, default all) at ``q_target`` [7] with stiff joint constraints.

        A stand-in for a person holding the arm at a displaced pose: the constraint force acts
        like a very stiff spring-damper (time constant ``timeconst``, default 10 ms) and wins
        against any torque within the limits. Call again to move the targets (e.g. a ramp).
        """
        q_target = np.broadcast_to(np.asarray(q_target, float), (self.n,))
        idx = np.arange(self.n) if joints is None else np.atleast_1d(np.asarray(joints, int))
        m, d = self.model, self.data
        for i in idx:
            e = self.panda.hold_eq_ids[i]
            m.eq_data[e, 0] = q_target[i] - m.qpos0[self._qadr[i]]  # equality: q - qpos0 = a0
            if timeconst is not None:
                m.eq_solref[e] = (timeconst, 1.0)
            d.eq_active[e] = 1
            self.held[i] = True
            self.hold_target[i] = q_target[i]
        self.events.append((self.tick, "hold", (self.held.copy(), self.hold_target.copy())))

    def release(self, joints: int | Sequence[int] | None = None) -> None:
        idx = np.arange(self.n) if joints is None else np.atleast_1d(np.asarray(joints, int))
        for i in idx:
            self.data.eq_active[self.panda.hold_eq_ids[i]] = 0
            self.held[i] = False
            self.hold_target[i] = np.nan
        self.events.append((self.tick, "hold", (self.held.copy(), self.hold_target.copy())))

    def set_obstacle(
        self,
        pos: Sequence[float] | np.ndarray | None = None,
        size: Sequence[float] | np.ndarray | None = None,
        enabled: bool = True,
    ) -> None:
        """Place the box obstacle (centre ``pos`` [3] in the world, half-sizes ``size`` [3]) and
        enable or disable it. A disabled obstacle is invisible and collides with nothing."""
        m, d, g = self.model, self.data, self.panda.obstacle_geom
        if pos is not None:
            d.mocap_pos[self.panda.obstacle_mocap] = np.asarray(pos, float)
        b = self.panda.obstacle_body
        if size is not None:  # keep every bounding volume MuJoCo precomputed in step with the new size
            m.geom_size[g] = np.asarray(size, float)
            m.geom_rbound[g] = float(np.linalg.norm(m.geom_size[g]))
            m.geom_aabb[g, 3:] = m.geom_size[g]
            for node in range(m.body_bvhadr[b], m.body_bvhadr[b] + m.body_bvhnum[b]):
                m.bvh_aabb[node, :3] = 0.0
                m.bvh_aabb[node, 3:] = m.geom_size[g]
        # the broad phase filters bodies by the OR of their geoms' contype/conaffinity, set at compile
        m.geom_contype[g] = m.geom_conaffinity[g] = m.body_contype[b] = m.body_conaffinity[b] = (
            1 if enabled else 0
        )
        m.geom_rgba[g, 3] = OBSTACLE_RGBA[3] if enabled else 0.0
        if self.panda.contacts_only_with_obstacle:
            if enabled:
                m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
            else:
                m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self.obstacle_enabled = bool(enabled)
        self.events.append(
            (
                self.tick,
                "obstacle",
                (bool(enabled), d.mocap_pos[self.panda.obstacle_mocap].copy(), m.geom_size[g].copy()),
            )
        )

    def contact_force(self) -> float:
        """Total normal force [N] of the current contacts with the obstacle."""
        total = 0.0
        f6 = np.zeros(6)
        g = self.panda.obstacle_geom
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            if c.geom1 == g or c.geom2 == g:
                mujoco.mj_contactForce(self.model, self.data, i, f6)
                total += abs(f6[0])
        return total


def _copy_model(m: mujoco.MjModel) -> mujoco.MjModel:
    import copy

    return copy.copy(m)  # mj_copyModel: a deep copy


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    idx = np.asarray(idx)
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx
