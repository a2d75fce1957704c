"""The 2-DOF arm of Table I as a MuJoCo model, with a real obstacle for the collisions.

The model is written here in Python (:func:`mjcf_xml`), from the same
:class:`~factorgraph_ai.sims.arm2dof.Arm2DofParams` as the analytic plant:

- the arm moves in the world x-y plane, gravity 9.81 along -y (so q1 = 0 is the horizontal
  +x axis and q = [-pi/2, 0] hangs straight down); two hinge joints about z;
- each link is a body with an explicit ``<inertial>``: mass m1 (m2), centre of mass at
  Lg1 (Lg2) along the link, inertia about z through the centre of mass I1z (I2z) (the
  x and y moments are set equal to it; they play no part in planar motion); link 2's
  joint sits at L1 along link 1; the capsule geoms have no mass;
- viscous joint damping D = diag(101.519, 103.8566), no armature, no joint limits,
  no friction loss; torque motors with gear 1 and no control range;
- ``integrator="Euler"``, ``timestep=1e-3`` and ``<flag eulerdamp="disable"/>``: without
  that flag MuJoCo's Euler integrator treats joint damping implicitly (it solves with
  M + h D), which with D ~ 100 and h = 1 ms is a visible difference from the analytic
  plant's explicit damping.

MuJoCo's q'' (``mj_forward``) equals the analytic M^-1 (tau - C q' - D q' - G) to ~1e-12
(tested). The remaining difference without obstacle is the update: MuJoCo's Euler is
*semi-implicit* (q'_{i+1} = q'_i + h q''_i, then q_{i+1} = q_i + h q'_{i+1}), the analytic
plant advances q with the old velocity (q_{i+1} = q_i + h q'_i). With the same torque
sequence the two trajectories differ by O(h): for the figure case (goal [-0.2, 0.3], 10 s,
a PD torque sequence replayed open loop) the largest joint difference is about 2e-3 rad,
checked to stay below 1e-2 rad in tests/sims. ``explicit_euler=True`` replaces ``mj_step``
by ``mj_forward`` plus the analytic plant's explicit update (MuJoCo still supplies the
dynamics and the contact forces); the two plants then agree to round-off without obstacle.

Batching: MuJoCo has no batched stepping API for closed-loop control with a new torque
every tick, so :class:`MujocoArm2Dof` holds one ``MjData`` per trial over one shared
``MjModel`` and loops over them in Python at each step (about 5-10 us per trial and tick).

Collisions are a real obstacle, not a freeze. Each trial has its own obstacles: small
spheres on mocap bodies (their poses live in ``MjData``, so every trial places its own).
When a trial's collision window opens (first step at which ``blocked`` is true),

- ``mode="path"`` (default): one sphere is put against each link, on the side the link
  is moving to (the sign of q'_1 for link 1 and of q'_2 for link 2; when a joint is at
  rest, the side of its goal, else +), touching the link's capsule at 80 % of its length;
- ``mode="clamp"``: two spheres per link, one on each side, so that the link is held in
  both directions;

and when the window closes they are parked far outside the plane. Contact is MuJoCo's
soft contact (solref 0.005 s critically damped, default solimp, friction 1, condim 3).

How this differs from the analytic "blocking" (q stays, q' = 0 exactly):

- contact is one-sided in ``mode="path"``: it stops motion into the obstacle, but the
  arm may move away from it (for instance pulled back by gravity or by its controller)
  and may slide along it; only ``mode="clamp"`` holds a link both ways;
- contact is soft: the links penetrate the spheres a little (more under larger pushing
  torque, e.g. the AIC's wind-up) and the impact bounces and dies out over ~0.1 s instead of
  stopping within one step; the velocity is small but not exactly zero during the window;
- the arm stops with the velocity it had *decaying through contact*, not instantly, and
  the obstacle placed at the window start cannot account for the arm's configuration
  later in the window: gravity and the controller can still rotate the arm about the
  contact points in ways the two contacts do not forbid (e.g. link 1 moving away from
  its sphere in ``mode="path"``).
"""

from __future__ import annotations

import copy
import functools

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from ..mujoco_health import CHECK_EVERY, SimulationError, check_torque, check_warnings
from ..plant import MujocoPort
from .plant import Q0, Arm2DofParams, SensorNoise

__all__ = ["mjcf_xml", "build_model", "MujocoArm2Dof", "LINK_RADIUS", "OBSTACLE_RADIUS"]

#: Capsule radius of the links (m); geometry only, no mass.
LINK_RADIUS = 0.04
#: Radius of the obstacle spheres (m).
OBSTACLE_RADIUS = 0.05
#: Contact ``solref`` (time constant, damping ratio) of the obstacles: stiffer than MuJoCo's
#: default 0.02 s (the time constant must stay >= 2 timesteps), so an impact dies out in ~0.1 s.
OBSTACLE_SOLREF = "0.005 1"
#: Where obstacles touch the links, as a fraction of the link length from its joint.
CONTACT_FRACTION = 0.8
#: Parking position of inactive obstacles (far out of the arm's plane).
_PARK = np.array([0.0, 0.0, 50.0])
_MODES = ("path", "clamp")


def mjcf_xml(params: Arm2DofParams | None = None, n_obstacles: int = 4, dt: float = 1e-3) -> str:
    """MJCF text of the arm with ``n_obstacles`` parked obstacle spheres (mocap bodies)."""
    p = params if params is not None else Arm2DofParams()
    r, ro = LINK_RADIUS, OBSTACLE_RADIUS
    obstacles = "\n".join(
        f'    <body name="obstacle{k}" mocap="true" pos="{_PARK[0]} {_PARK[1]} {_PARK[2] + 2 * k}">\n'
        f'      <geom name="obstacle{k}" type="sphere" size="{ro}" contype="0" conaffinity="1" '
        f'solref="{OBSTACLE_SOLREF}" rgba="0.9 0.5 0.1 1"/>\n'
        f"    </body>"
        for k in range(n_obstacles)
    )
    return f"""<mujoco model="arm2dof">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{dt!r}" integrator="Euler" gravity="0 {-p.g!r} 0">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 0 1" limited="false" armature="0" frictionloss="0"/>
    <geom type="capsule" contype="1" conaffinity="0" mass="0" friction="1 0.005 0.0001"/>
    <motor gear="1" ctrllimited="false"/>
  </default>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="q1" damping="{p.D[0]!r}"/>
      <inertial pos="{p.Lg1!r} 0 0" mass="{p.m1!r}" diaginertia="{p.I1z!r} {p.I1z!r} {p.I1z!r}"/>
      <geom name="link1" fromto="0 0 0 {p.L1!r} 0 0" size="{r}" rgba="0.3 0.4 0.8 1"/>
      <body name="link2" pos="{p.L1!r} 0 0">
        <joint name="q2" damping="{p.D[1]!r}"/>
        <inertial pos="{p.Lg2!r} 0 0" mass="{p.m2!r}" diaginertia="{p.I2z!r} {p.I2z!r} {p.I2z!r}"/>
        <geom name="link2" fromto="0 0 0 {p.L2!r} 0 0" size="{r}" rgba="0.3 0.7 0.5 1"/>
      </body>
    </body>
{obstacles}
  </worldbody>
  <actuator>
    <motor name="tau1" joint="q1"/>
    <motor name="tau2" joint="q2"/>
  </actuator>
</mujoco>
"""


def build_model(
    params: Arm2DofParams | None = None, n_obstacles: int = 4, dt: float = 1e-3
) -> mujoco.MjModel:
    """Compile :func:`mjcf_xml` into an ``MjModel`` (a copy of the one compiled for these
    settings: compiling the XML took a millisecond, a third of a short run's own costs)."""
    p = params if params is not None else Arm2DofParams()
    try:
        hash(p)
    except TypeError:  # fields given as arrays: compiled each time
        return mujoco.MjModel.from_xml_string(mjcf_xml(p, n_obstacles, dt))
    return copy.copy(_compiled(p, int(n_obstacles), float(dt)))  # mj_copyModel: a deep copy


@functools.lru_cache(maxsize=16)
def _compiled(params: Arm2DofParams, n_obstacles: int, dt: float) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(mjcf_xml(params, n_obstacles, dt))


class MujocoArm2Dof:
    """Batched MuJoCo arm with the same interface as :class:`~factorgraph_ai.sims.arm2dof.Arm2Dof`:
    ``q``, ``dq`` [B, 2], :meth:`sense`, :meth:`step(tau, blocked)`, :meth:`reset`.

    ``blocked`` [B] here switches each trial's obstacles on (rising edge: placed against
    the arm where it is now) and off (falling edge: parked); see the module docstring for
    how that differs from the analytic freeze. :meth:`set_goal` gives the side to place
    an obstacle on for a joint at rest.
    """

    def __init__(
        self,
        batch: int = 1,
        params: Arm2DofParams | None = None,
        q0: ArrayLike | None = None,
        dq0: ArrayLike | None = None,
        dt: float = 1e-3,
        noise_std: ArrayLike = 1e-3,
        seed: int = 0,
        trial_ids: ArrayLike | None = None,
        mode: str = "path",
        explicit_euler: bool = False,
    ) -> None:
        if int(batch) < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        if mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
        self.batch = int(batch)
        self.params = params if params is not None else Arm2DofParams()
        self.dt = float(dt)
        self.mode = mode
        self.explicit_euler = bool(explicit_euler)
        ns = np.broadcast_to(np.asarray(noise_std, dtype=float), (2,))
        if np.any(ns < 0) or not np.all(np.isfinite(ns)):
            raise ValueError(f"noise_std must be non-negative, got {noise_std!r}")
        self.noise_std = (float(ns[0]), float(ns[1]))
        self._noise = SensorNoise(self.batch, seed, trial_ids) if np.any(ns > 0) else None
        self.model = build_model(self.params, n_obstacles=4, dt=self.dt)
        # One MjData per trial: MuJoCo steps one state at a time (loop over B below).
        self.data = [mujoco.MjData(self.model) for _ in range(self.batch)]
        self.q = np.empty((self.batch, 2))
        self.dq = np.empty((self.batch, 2))
        self.goal: np.ndarray | None = None
        self._active = np.zeros(self.batch, dtype=bool)
        self.reset(q0, dq0)

    # -- state --------------------------------------------------------------------------
    def reset(self, q0: ArrayLike | None = None, dq0: ArrayLike | None = None) -> None:
        """Set the state (broadcast to [B, 2]; default hanging down at rest) and park all obstacles."""
        self.q[...] = np.broadcast_to(np.asarray(Q0 if q0 is None else q0, dtype=float), (self.batch, 2))
        self.dq[...] = np.broadcast_to(np.asarray(0.0 if dq0 is None else dq0, dtype=float), (self.batch, 2))
        for b, d in enumerate(self.data):
            mujoco.mj_resetData(self.model, d)
            d.qpos[:] = self.q[b]
            d.qvel[:] = self.dq[b]
            self._park(d)
            mujoco.mj_forward(self.model, d)
        self._active[:] = False
        self._ticks = 0  # for the periodic read of MuJoCo's warning counters

    def set_goal(self, goal: ArrayLike | None) -> None:
        """Goal [2] or [B, 2]: the side an obstacle goes to for a joint at rest at window start."""
        self.goal = (
            None if goal is None else np.broadcast_to(np.asarray(goal, dtype=float), (self.batch, 2)).copy()
        )

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """Noisy readings (y_q, y_q'), new arrays [B, 2] (same noise model as the analytic plant)."""
        if self._noise is None:
            return self.q.copy(), self.dq.copy()
        z = self._noise.draw()
        return self.q + self.noise_std[0] * z[:, 0:2], self.dq + self.noise_std[1] * z[:, 2:4]

    # -- obstacles ----------------------------------------------------------------------
    def _park(self, d: mujoco.MjData) -> None:
        for k in range(d.mocap_pos.shape[0]):
            d.mocap_pos[k] = _PARK + np.array([0.0, 0.0, 2.0 * k])

    def obstacle_positions(self, b: int) -> np.ndarray:
        """World positions [4, 3] of trial b's obstacle spheres (parked ones have z = 50 or more)."""
        return self.data[b].mocap_pos.copy()

    def _place(self, b: int) -> None:
        """Put trial b's obstacles against its links, where the arm is now."""
        d = self.data[b]
        q1, q2 = d.qpos[0], d.qpos[1]
        p = self.params
        gap = LINK_RADIUS + OBSTACLE_RADIUS
        th = (q1, q1 + q2)
        base = (np.zeros(2), p.L1 * np.array([np.cos(q1), np.sin(q1)]))
        length = (p.L1, p.L2)
        for k in range(2):
            u = np.array([np.cos(th[k]), np.sin(th[k])])
            n = np.array([-u[1], u[0]])  # direction a positive joint rotation moves the link
            point = base[k] + CONTACT_FRACTION * length[k] * u
            w = d.qvel[k]
            if abs(w) > 1e-3:
                side = np.sign(w)
            elif self.goal is not None and self.goal[b, k] != d.qpos[k]:
                side = np.sign(self.goal[b, k] - d.qpos[k])
            else:
                side = 1.0
            sides = (side,) if self.mode == "path" else (side, -side)
            for j, s in enumerate(sides):
                c = point + s * gap * n
                d.mocap_pos[2 * k + j] = (c[0], c[1], 0.0)
        mujoco.mj_forward(self.model, d)

    # -- dynamics -----------------------------------------------------------------------
    def step(self, tau: ArrayLike, blocked: ArrayLike | None = None) -> None:
        """One ``mj_step`` per trial with ctrl = tau [B, 2] (or [2]), applied now.

        ``blocked`` (bool [B] or None = no trial blocked) switches the obstacles of each
        trial on (where it is false -> true) and off (true -> false, or None).
        """
        tau = np.broadcast_to(np.asarray(tau, dtype=float), (self.batch, 2))
        check_torque(tau, "the 2-DOF arm's MJCF", self.data[0].time)
        if blocked is None and self._active.any():
            blocked = np.zeros(self.batch, dtype=bool)  # None means: nothing blocked now
        if blocked is not None:
            blocked = np.asarray(blocked, dtype=bool)
            if blocked.shape != (self.batch,):
                raise ValueError(f"blocked must have shape ({self.batch},), got {blocked.shape}")
            changed = np.flatnonzero(blocked != self._active)
            for b in changed.tolist():  # Python ints, the indices _place takes
                if blocked[b]:
                    self._place(b)
                else:
                    self._park(self.data[b])
                self._active[b] = blocked[b]
        m = self.model
        h = self.dt
        # MuJoCo has no batch API for per-tick closed-loop stepping: loop over the trials.
        for b, d in enumerate(self.data):
            d.ctrl[:] = tau[b]
            if self.explicit_euler:
                # MuJoCo's dynamics (with contact forces), the analytic plant's update.
                mujoco.mj_forward(m, d)
                qvel = d.qvel.copy()
                d.qvel[:] = qvel + h * d.qacc
                d.qpos[:] = d.qpos + h * qvel
                d.time += h
            else:
                mujoco.mj_step(m, d)
            self.q[b] = d.qpos
            self.dq[b] = d.qvel
        self._check_health()

    # -- the loop's fast path (sims/plant.py's MujocoPort) -----------------------------------
    def port(self) -> MujocoPort | None:
        """Views of the one trial's qpos, qvel and ctrl and one ``mj_step``, for the loop's fast
        and compiled paths: a batch of one, MuJoCo's own Euler (not ``explicit_euler``) and no
        obstacle in place; else None (the loop calls :meth:`sense` and :meth:`step`). Through
        the port the plant's ``q``, ``dq`` and counters are not kept: :meth:`sync` after the run."""
        if self.batch != 1 or self.explicit_euler or self._active.any():
            return None
        d, joints = self.data[0], np.arange(2)
        advance = functools.partial(mujoco.mj_step, self.model, d)
        return MujocoPort(
            d.qpos[0:2], d.qvel[0:2], d.ctrl[0:2], advance,
            model=self.model, data=d, addresses=(joints, joints, joints), substeps=1,
        )  # fmt: skip

    def sensor_noise(self, ticks: int) -> np.ndarray:
        """The next ``ticks`` ticks' sensor noise of the one trial, [ticks, 2, 2] (position,
        velocity): what :meth:`sense` would add tick by tick, the same products."""
        if self._noise is None:
            return np.zeros((ticks, 2, 2))
        noise = self._noise.take(ticks).reshape(ticks, 2, 2)  # a tick's (q1, q2), then (q'1, q'2)
        noise *= np.array(self.noise_std)[:, None]  # in place: one pass instead of a copy and two
        return noise

    def coast(self, ticks: int) -> None:
        """``ticks`` control periods of every trial with the controls as they are, one
        ``mj_step(m, d, nstep)`` call each: MuJoCo alone, the limit `fgai bench panda` measures
        the arm's closed loop against (``q``, ``dq`` are not kept: :meth:`sync` after)."""
        for d in self.data:
            mujoco.mj_step(self.model, d, int(ticks))

    def sync(self, ticks: int) -> None:
        """After ``ticks`` ticks through the port: ``q``, ``dq`` and the tick count from MuJoCo's
        memory, then the health checks :meth:`step` makes (finite state, instability counters)."""
        self.q[0] = self.data[0].qpos
        self.dq[0] = self.data[0].qvel
        self._ticks += int(ticks)
        self.check_health()

    @property
    def time(self) -> float:
        """Simulated seconds since the reset (steps times dt)."""
        return self._ticks * self.dt

    def contacts(self) -> np.ndarray:
        """Active contacts per trial [B] after the last step."""
        return np.array([d.ncon for d in self.data])

    def check_health(self) -> None:
        """SimulationError when a state is not finite or MuJoCo counted an instability."""
        if not np.all(np.isfinite(self.q)) or not np.all(np.isfinite(self.dq)):
            raise SimulationError(f"the plant state became non-finite by t = {self.time:.3f} s")
        for d in self.data:
            check_warnings(d, "the 2-DOF arm's MJCF", d.time)

    def _check_health(self) -> None:
        """Every CHECK_EVERY ticks, MuJoCo's instability counters of each trial (mujoco_health)."""
        self._ticks += 1
        if not self._ticks % CHECK_EVERY:
            for d in self.data:
                check_warnings(d, "the 2-DOF arm's MJCF", d.time)

    def contact_count(self, b: int) -> int:
        """Number of active contacts of trial b (after the last step)."""
        return int(self.data[b].ncon)
