"""The analytic planar 2-DOF arm of Table I, vectorised over a batch of trials.

Rigid two-link arm in a vertical plane, torque inputs, gravity acting, no gravity
compensation. q = [q1, q2]: q1 from the horizontal axis, q2 relative to link 1.

    M(q) q'' + C(q, q') q' + D q' + G(q) = tau

with (b = m2 L1 Lg2, c2 = cos q2, s2 = sin q2)

    M11 = I1z + I2z + m1 Lg1^2 + m2 (L1^2 + Lg2^2 + 2 L1 Lg2 c2)
    M12 = M21 = I2z + m2 (Lg2^2 + L1 Lg2 c2),      M22 = I2z + m2 Lg2^2
    C   = [[-b s2 q2', -b s2 (q1' + q2')], [b s2 q1', 0]]
    G   = g [m1 Lg1 cos q1 + m2 (Lg2 cos(q1+q2) + L1 cos q1),  m2 Lg2 cos(q1+q2)]

Integration is explicit Euler with h = 1 ms, the position advanced with the *old*
velocity: q_{i+1} = q_i + h q'_i, q'_{i+1} = q'_i + h q''_i (q''_i evaluated at q_i, q'_i).

What lives where:

- :class:`Arm2Dof` is the plant only: one call of :meth:`Arm2Dof.step` applies the torque
  it is given *now*. The one-tick actuation delay of the protocol (the plant at tick i uses
  the torque computed at tick i-1) is implemented in :func:`factorgraph_ai.sims.arm2dof.simulate`,
  which holds the previous torque and passes it here.
- The collision "blocking" is a per-trial boolean mask passed to :meth:`Arm2Dof.step`:
  a blocked trial keeps q and gets q' = 0 for that step. ``simulate`` computes the mask
  ``t_c < t < t_c + duration`` from per-trial arrays.
- Sensors (:meth:`Arm2Dof.sense`): y_q = q + N(0, s^2), y_q' = q' + N(0, s^2), s = 0.001
  by default (0 allowed), independent per joint and tick. Trial b draws its noise from its
  own stream ``numpy.random.SeedSequence(seed, spawn_key=(trial_id_b,))``, so a trial's noise
  does not depend on which batch it runs in (a batch equals a loop of single trials).

Everything works on arrays [B, 2] with a fixed handful of numpy operations per tick; the
2x2 mass matrix is inverted in closed form (det = M11 M22 - M12^2 = a d - d^2 - b^2 c2^2 > 0).
With numba (a core dependency) :meth:`Arm2Dof.step` and :meth:`Arm2Dof.sense` run
as one compiled loop over the batch each (``_plant_kernel``: the same operations in the same
order; only sin and cos may round differently); ``FACTORGRAPH_AI_KERNEL=numpy`` forces numpy.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai.values import float_array

from . import _plant_kernel

__all__ = [
    "Arm2DofParams",
    "Arm2Dof",
    "Q0",
    "mass_matrix",
    "coriolis_matrix",
    "gravity_torque",
    "forward_dynamics",
    "energy",
    "SensorNoise",
]

#: Start configuration of every run: hanging straight down, at rest.
Q0 = (-np.pi / 2, 0.0)


@dataclass(frozen=True)
class Arm2DofParams:
    """Physical parameters of the 2-DOF arm (defaults: the paper's arm).

    ``L2`` is not used by the dynamics (only for drawing and the MuJoCo geometry).
    ``D`` is the diagonal of the viscous joint friction matrix (N m s / rad).
    """

    I1z: float = 1.0209
    I2z: float = 1.0218
    m1: float = 2.1368
    m2: float = 2.2418
    L1: float = 1.0446
    L2: float = 1.0111
    Lg1: float = 0.5451
    Lg2: float = 0.5075
    g: float = 9.81
    D: tuple[float, float] = (101.519, 103.8566)

    def __post_init__(self) -> None:
        for name in ("I1z", "I2z", "m1", "m2", "L1", "L2", "Lg1", "Lg2"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"Arm2DofParams.{name} must be a positive finite number, got {v!r}")
        if len(self.D) != 2 or not all(np.isfinite(d) and d >= 0 for d in self.D):
            raise ValueError(f"Arm2DofParams.D must be two non-negative numbers, got {self.D!r}")
        if not np.isfinite(self.g):
            raise ValueError(f"Arm2DofParams.g must be finite, got {self.g!r}")
        object.__setattr__(self, "D", (float(self.D[0]), float(self.D[1])))

    # Constants of the closed-form dynamics (cheap; the plant caches them).
    @property
    def a(self) -> float:
        """M11 without the cos q2 term: I1z + I2z + m1 Lg1^2 + m2 (L1^2 + Lg2^2)."""
        return self.I1z + self.I2z + self.m1 * self.Lg1**2 + self.m2 * (self.L1**2 + self.Lg2**2)

    @property
    def b(self) -> float:
        """m2 L1 Lg2 (the coupling coefficient)."""
        return self.m2 * self.L1 * self.Lg2

    @property
    def d(self) -> float:
        """M22 = I2z + m2 Lg2^2."""
        return self.I2z + self.m2 * self.Lg2**2


# --------------------------------------------------------------------------------------
# Closed-form terms, for any leading batch shape (used by tests and by the MuJoCo check).
# --------------------------------------------------------------------------------------


def mass_matrix(params: Arm2DofParams, q: ArrayLike) -> np.ndarray:
    """M(q), shape [..., 2, 2], entry by entry as written in the model."""
    p = params
    q = np.asarray(q, dtype=float)
    c2 = np.cos(q[..., 1])
    M = np.empty(q.shape[:-1] + (2, 2))
    M[..., 0, 0] = p.I1z + p.I2z + p.m1 * p.Lg1**2 + p.m2 * (p.L1**2 + p.Lg2**2 + 2 * p.L1 * p.Lg2 * c2)
    M[..., 0, 1] = M[..., 1, 0] = p.I2z + p.m2 * (p.Lg2**2 + p.L1 * p.Lg2 * c2)
    M[..., 1, 1] = p.I2z + p.m2 * p.Lg2**2
    return M


def coriolis_matrix(params: Arm2DofParams, q: ArrayLike, dq: ArrayLike) -> np.ndarray:
    """C(q, q'), shape [..., 2, 2], entry by entry as written in the model."""
    p = params
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    h = p.m2 * p.L1 * p.Lg2 * np.sin(q[..., 1])
    C = np.zeros(q.shape[:-1] + (2, 2))
    C[..., 0, 0] = -h * dq[..., 1]
    C[..., 0, 1] = -h * (dq[..., 0] + dq[..., 1])
    C[..., 1, 0] = h * dq[..., 0]
    return C


def gravity_torque(params: Arm2DofParams, q: ArrayLike) -> np.ndarray:
    """G(q), shape [..., 2]."""
    p = params
    q = np.asarray(q, dtype=float)
    c1 = np.cos(q[..., 0])
    c12 = np.cos(q[..., 0] + q[..., 1])
    G = np.empty(q.shape)
    G[..., 0] = p.g * (p.m1 * p.Lg1 * c1 + p.m2 * (p.Lg2 * c12 + p.L1 * c1))
    G[..., 1] = p.g * p.m2 * p.Lg2 * c12
    return G


def forward_dynamics(params: Arm2DofParams, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> np.ndarray:
    """q'' = M(q)^-1 (tau - C q' - D q' - G), shape [..., 2] (reference evaluation
    with a generic linear solve; the plant uses its own closed form)."""
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    tau = np.broadcast_to(np.asarray(tau, dtype=float), q.shape)
    M = mass_matrix(params, q)
    C = coriolis_matrix(params, q, dq)
    rhs = tau - np.einsum("...ij,...j->...i", C, dq) - np.asarray(params.D) * dq - gravity_torque(params, q)
    return np.linalg.solve(M, rhs[..., None])[..., 0]


def energy(params: Arm2DofParams, q: ArrayLike, dq: ArrayLike) -> np.ndarray:
    """Kinetic plus potential energy 1/2 q'^T M q' + V(q), V = g (m1 Lg1 sin q1 +
    m2 (L1 sin q1 + Lg2 sin(q1+q2))) (height measured along the upward vertical), shape [...]."""
    p = params
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    M = mass_matrix(p, q)
    kin = 0.5 * np.einsum("...i,...ij,...j->...", dq, M, dq)
    s1 = np.sin(q[..., 0])
    s12 = np.sin(q[..., 0] + q[..., 1])
    pot = p.g * (p.m1 * p.Lg1 * s1 + p.m2 * (p.L1 * s1 + p.Lg2 * s12))
    return kin + pot


# --------------------------------------------------------------------------------------
# Sensor noise with one stream per trial.
# --------------------------------------------------------------------------------------


class SensorNoise:
    """Standard-normal draws [B, 4] per tick (order y_q1, y_q2, y_q'1, y_q'2), trial b
    from its own generator seeded by ``SeedSequence(seed, spawn_key=(trial_ids[b],))``.

    Draws are produced ``chunk`` ticks at a time (one generator call per trial per chunk,
    so there is no Python loop over the batch at every tick); the values do not depend
    on the chunk size.
    """

    def __init__(
        self, batch: int, seed: int = 0, trial_ids: ArrayLike | None = None, chunk: int = 1024
    ) -> None:
        if trial_ids is None:
            trial_ids = np.arange(batch)
        trial_ids = np.asarray(trial_ids, dtype=np.int64).reshape(-1)
        if trial_ids.shape[0] != batch:
            raise ValueError(f"trial_ids has {trial_ids.shape[0]} entries for a batch of {batch}")
        if np.any(trial_ids < 0):
            raise ValueError("trial_ids must be non-negative integers")
        self.batch = int(batch)
        self.seed = int(seed)
        self.trial_ids = trial_ids
        self.chunk = max(1, int(chunk))
        self._gens = [
            np.random.Generator(np.random.PCG64(np.random.SeedSequence(self.seed, spawn_key=(int(k),))))
            for k in trial_ids
        ]
        # trial-major, so each generator fills its own contiguous block in place
        self._buf = np.empty((self.batch, self.chunk, 4))
        self._pos = self.chunk

    def _refill(self) -> None:
        for b, gen in enumerate(self._gens):
            gen.standard_normal(out=self._buf[b])
        self._pos = 0

    def take(self, ticks: int) -> np.ndarray:
        """The next ``ticks`` ticks' draws at once, [ticks, B, 4]: the values (and the generators'
        state after) of ``ticks`` calls of :meth:`draw`, copied a chunk at a time."""
        out = np.empty((ticks, self.batch, 4))
        done = 0
        while done < ticks:
            if self._pos >= self.chunk:
                self._refill()
            n = min(ticks - done, self.chunk - self._pos)
            out[done : done + n] = self._buf[:, self._pos : self._pos + n].transpose(1, 0, 2)
            self._pos += n
            done += n
        return out

    def draw(self) -> np.ndarray:
        """The next tick's standard-normal draws, [B, 4] (a view valid until the next call)."""
        if self._pos >= self.chunk:
            self._refill()
        out = self._buf[:, self._pos]
        self._pos += 1
        return out


def _checked_params(
    params: Arm2DofParams | Sequence[Arm2DofParams] | None, batch: int
) -> Arm2DofParams | tuple[Arm2DofParams, ...]:
    """One arm for every trial, or a tuple of one arm per trial (checked against the batch)."""
    if params is None:
        return Arm2DofParams()
    if isinstance(params, Arm2DofParams):
        return params
    arms = tuple(params)
    if len(arms) != batch or not all(isinstance(p, Arm2DofParams) for p in arms):
        raise ValueError(f"params must be one Arm2DofParams or a sequence of {batch} (one per trial)")
    return arms


def _noise_levels(noise_std: ArrayLike, batch: int) -> tuple[float | np.ndarray, float | np.ndarray]:
    """(position, velocity) standard deviations: floats, or columns [B, 1] for per-trial levels."""
    ns = float_array(noise_std, "noise_std")
    if np.any(ns < 0) or not np.all(np.isfinite(ns)):
        raise ValueError(f"noise_std must be non-negative, got {noise_std!r}")
    if ns.ndim == 2:
        if ns.shape != (batch, 2):
            raise ValueError(f"per-trial noise_std must have shape ({batch}, 2), got {ns.shape}")
        return ns[:, 0:1].copy(), ns[:, 1:2].copy()
    pair = np.broadcast_to(ns, (2,))
    return float(pair[0]), float(pair[1])


# --------------------------------------------------------------------------------------
# The batched plant.
# --------------------------------------------------------------------------------------


class Arm2Dof:
    """Batched analytic 2-DOF arm: state ``q``, ``dq`` of shape [B, 2].

    Parameters
    ----------
    batch : number of trials B.
    params : :class:`Arm2DofParams`, or a sequence of B of them (one arm per trial: the
        model errors of a robustness sweep).
    q0, dq0 : start state, [2] or [B, 2]; default q = [-pi/2, 0], q' = 0.
    dt : Euler step h (s), 1e-3 by default.
    noise_std : sensor noise standard deviation (rad, rad/s), scalar or [2] for
        (position, velocity), or [B, 2] (one pair per trial); 0 gives exact readings and
        draws no random numbers.
    seed, trial_ids : noise streams (see :class:`SensorNoise`).

    :meth:`step` applies the torque given to it immediately: the actuation delay is the
    caller's business (see :func:`factorgraph_ai.sims.arm2dof.simulate`).
    """

    def __init__(
        self,
        batch: int = 1,
        params: Arm2DofParams | Sequence[Arm2DofParams] | None = None,
        q0: ArrayLike | None = None,
        dq0: ArrayLike | None = None,
        dt: float = 1e-3,
        noise_std: ArrayLike = 1e-3,
        seed: int = 0,
        trial_ids: ArrayLike | None = None,
    ) -> None:
        if int(batch) < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number, got {dt!r}")
        self.batch = int(batch)
        self.params = _checked_params(params, self.batch)
        self.dt = float(dt)
        self.noise_std = _noise_levels(noise_std, self.batch)
        any_noise = any(np.any(level > 0) for level in self.noise_std)
        self._noise = SensorNoise(self.batch, seed, trial_ids) if any_noise else None
        self._precompute(self.params)
        self._consts = self._kernel_constants()
        self._no_block = np.zeros(self.batch, dtype=bool)
        self.blocked = self._no_block  # the trials frozen in the last step (the Plant's contacts)
        self.q = np.empty((self.batch, 2))
        self.dq = np.empty((self.batch, 2))
        self.reset(q0, dq0)

    def _precompute(self, params: Arm2DofParams | tuple[Arm2DofParams, ...]) -> None:
        """The constants of the closed form: scalars for one arm, arrays [B] (and [B, 2] for D)
        when every trial has its own arm. Elementwise, so a trial's numbers do not depend on
        the arms beside it in the batch."""
        arms = params if isinstance(params, tuple) else (params,)

        def per_arm(value: Callable[[Arm2DofParams], float]) -> float | np.ndarray:
            values = np.array([value(p) for p in arms])
            return float(values[0]) if not isinstance(params, tuple) else values

        self._a = per_arm(lambda p: p.a)
        self._b = per_arm(lambda p: p.b)
        self._d = per_arm(lambda p: p.d)
        self._ad_dd = per_arm(lambda p: p.a * p.d - p.d**2)
        self._g1 = per_arm(lambda p: p.g * (p.m1 * p.Lg1 + p.m2 * p.L1))
        self._g2 = per_arm(lambda p: p.g * p.m2 * p.Lg2)
        D = np.array([p.D for p in arms], dtype=float)
        self._D = D if isinstance(params, tuple) else D[0]

    def _kernel_constants(self) -> np.ndarray | None:
        """The compiled step's constants, for one arm shared by the batch; None when every trial
        has its own arm (a sweep's model errors), which the numpy step handles elementwise."""
        if np.ndim(self._a) != 0:
            return None
        D = np.asarray(self._D, dtype=float)
        return np.array([self._a, self._b, self._d, self._ad_dd, self._g1, self._g2, *D, self.dt])

    # -- state --------------------------------------------------------------------------
    def reset(self, q0: ArrayLike | None = None, dq0: ArrayLike | None = None) -> None:
        """Set the state (q0, dq0 broadcast to [B, 2]; defaults: hanging down, at rest)."""
        self.q[...] = np.broadcast_to(np.asarray(Q0 if q0 is None else q0, dtype=float), (self.batch, 2))
        self.dq[...] = np.broadcast_to(np.asarray(0.0 if dq0 is None else dq0, dtype=float), (self.batch, 2))
        self.steps = 0
        self.blocked = self._no_block

    @property
    def time(self) -> float:
        """Simulated seconds since the reset (steps times h)."""
        return self.steps * self.dt

    def contacts(self) -> np.ndarray:
        """Per trial [B]: 1 when it was blocked (frozen) in the last step, else 0."""
        return self.blocked.astype(int)

    def check_health(self) -> None:
        """:class:`~factorgraph_ai.sims.mujoco_health.SimulationError` when the state is not finite."""
        if not np.all(np.isfinite(self.q)) or not np.all(np.isfinite(self.dq)):
            from ..mujoco_health import SimulationError

            raise SimulationError(f"the plant state became non-finite by t = {self.time:.3f} s")

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """Noisy readings (y_q, y_q') of the current state, new arrays [B, 2]."""
        if self._noise is None:
            return self.q.copy(), self.dq.copy()
        z = self._noise.draw()
        if _plant_kernel.SENSE is not None and isinstance(self.noise_std[0], float):
            y_q, y_dq = np.empty((self.batch, 2)), np.empty((self.batch, 2))
            _plant_kernel.SENSE(self.q, self.dq, z, self.noise_std[0], self.noise_std[1], y_q, y_dq)
            return y_q, y_dq
        return self.q + self.noise_std[0] * z[:, 0:2], self.dq + self.noise_std[1] * z[:, 2:4]

    # -- dynamics -----------------------------------------------------------------------
    def acceleration(
        self, tau: ArrayLike, q: np.ndarray | None = None, dq: np.ndarray | None = None
    ) -> np.ndarray:
        """q'' at (q, q') (default: the current state) under torque tau [B, 2], a new
        array [B, 2]. Closed-form 2x2 inverse, about 30 elementwise numpy operations."""
        q = self.q if q is None else q
        dq = self.dq if dq is None else dq
        tau = np.asarray(tau, dtype=float)
        if tau.shape != q.shape:
            tau = np.broadcast_to(tau, q.shape)
        q1 = q[:, 0]
        q2 = q[:, 1]
        w1 = dq[:, 0]
        w2 = dq[:, 1]
        c2 = np.cos(q2)
        hs = np.sin(q2)
        hs *= self._b  # b sin q2
        g12 = np.cos(q1 + q2)
        g12 *= self._g2  # g m2 Lg2 cos(q1+q2)
        # r = tau - D q' - G - C q'   (columns)
        r = tau - self._D * dq
        r1 = r[:, 0]
        r2 = r[:, 1]
        r1 -= self._g1 * np.cos(q1)
        r1 -= g12
        r1 += hs * w2 * (w1 + w1 + w2)
        r2 -= g12
        r2 -= hs * w1 * w1
        c2 *= self._b  # b cos q2
        inv_det = 1.0 / (self._ad_dd - c2 * c2)
        m12 = c2 + self._d
        out = np.empty_like(r)
        # q''1 = (M22 r1 - M12 r2) / det,  q''2 = (M11 r2 - M12 r1) / det,  M11 = a + 2 b c2
        np.multiply(r1, self._d, out=out[:, 0])
        out[:, 0] -= m12 * r2
        np.multiply(c2 + c2 + self._a, r2, out=out[:, 1])
        out[:, 1] -= m12 * r1
        out *= inv_det[:, None]
        return out

    def step(self, tau: ArrayLike, blocked: ArrayLike | None = None) -> None:
        """Advance one Euler step of h with torque tau [B, 2] (or [2]), applied now.

        ``blocked`` (bool [B] or None): trials frozen during this step keep q and get q' = 0.
        With numba installed the step runs compiled (:mod:`._plant_kernel`, the same arithmetic).
        """
        if blocked is not None:
            blocked = np.asarray(blocked, dtype=bool)
            if blocked.shape != (self.batch,):
                raise ValueError(f"blocked must have shape ({self.batch},), got {blocked.shape}")
        self.steps += 1
        self.blocked = self._no_block if blocked is None else blocked
        if _plant_kernel.STEP is not None and self._consts is not None:
            tau = np.asarray(tau, dtype=float)
            if tau.shape != self.q.shape or not tau.flags.c_contiguous:
                tau = np.ascontiguousarray(np.broadcast_to(tau, self.q.shape))
            mask = self._no_block if blocked is None else blocked
            _plant_kernel.STEP(self.q, self.dq, tau, mask, blocked is not None, self._consts)
            return
        qdd = self.acceleration(tau)
        qdd *= self.dt
        idx = None
        if blocked is not None:
            if blocked.any():
                idx = np.flatnonzero(blocked)
                q_keep = self.q[idx]
        self.q += self.dt * self.dq  # position advanced with the old velocity
        self.dq += qdd
        if idx is not None:
            # Frozen trials: q stays where it was, q' = 0.
            self.q[idx] = q_keep
            self.dq[idx] = 0.0
