"""What every controller shares: the tick-by-tick interface, input checks, and the
read-outs (free energy, sensory prediction error) taken from the compiled graph.

A controller holds its packed beliefs z and a buffer v = [z, w] of this tick's beliefs
and inputs. A tick writes the inputs into v and applies one precomposed affine map built
from the compiled free energy, so no gradient is ever written by hand here.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai import DataError, DimensionError, DivergenceError, FactorGraph
from factorgraph_ai.values import finite_array, float_array

#: a tick map whose spectral radius exceeds this grows some belief every tick
STABLE_RADIUS = 1.0 + 1e-9


def per_joint(value: ArrayLike, n: int, what: str, allow_matrix: bool = False) -> np.ndarray:
    """A scalar or a per-joint vector (or, where allowed, an n x n matrix) as a finite float array."""
    arr = finite_array(value, what)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape == (n,):
        return arr.copy()
    if allow_matrix and arr.shape == (n, n):
        return arr.copy()
    shapes = f"a scalar or {n} per-joint values" + (f" or an {n}x{n} matrix" if allow_matrix else "")
    raise DimensionError(f"{what} has shape {arr.shape}; give {shapes}")


def torque_limits_of(value: ArrayLike | None, n: int) -> np.ndarray | None:
    """None (no limit) or a positive, finite limit per joint: a NaN limit would clip every torque
    to NaN, and a negative one would pin the torque to a constant."""
    if value is None:
        return None
    limits = per_joint(value, n, "torque_limits")
    if np.any(limits <= 0):
        raise DataError(
            f"torque_limits must be positive (N m per joint), got {limits.tolist()}; pass None for no limit"
        )
    return limits


class Controller:
    """Base class: reset(q0, dq0), then step(y_q, y_dq, goal, goal_velocity=None) -> u."""

    #: the u-AIC uses a velocity reference; the AIC only the position goal
    uses_velocity_reference = False

    def __init__(self, graph: FactorGraph, n_joints: int, dt: float, sensor_factor: str) -> None:
        if not isinstance(dt, (int, float, np.integer, np.floating)) or not np.isfinite(dt) or dt <= 0:
            raise DataError(f"dt must be a positive number of seconds, got {dt!r}")
        self.graph = graph
        self.fe = graph.compile()
        self.n = int(n_joints)
        self.dt = float(dt)
        self._sensor_factor = sensor_factor
        self._sensor_rows = self.fe.term_rows(sensor_factor)
        lay = self.fe.layout
        self._nz, self._nw = lay.nz, lay.nw
        self._w = {name: slice(lay.nz + sl.start, lay.nz + sl.stop) for name, sl in lay.w_slices.items()}
        self._buffers = None
        self._batch = None

    # -- state -------------------------------------------------------------------------------
    def _allocate(self, batch: int | None, z0: np.ndarray) -> None:
        """Two buffers v = [z, w], used in turn, so last tick's inputs stay readable."""
        shape = (self._nz + self._nw,) if batch is None else (batch, self._nz + self._nw)
        self._buffers = [np.zeros(shape), np.zeros(shape)]
        self._turn = 0
        self._batch = batch
        self._z = np.broadcast_to(z0, shape[:-1] + (self._nz,)).copy()
        self._v_used = self._buffers[1]
        self._v_used[..., : self._nz] = self._z
        self._ticks, self._readout_tick = 0, -1

    def _shape(self, arr: ArrayLike, what: str) -> np.ndarray:
        arr = finite_array(arr, f"{type(self).__name__}.reset: {what}")
        if arr.shape == (self.n,) or (arr.ndim == 2 and arr.shape[1] == self.n):
            return arr
        raise DimensionError(
            f"{what} has shape {arr.shape}; expected [{self.n}] or [B, {self.n}] for {self.n} joints"
        )

    def _batch_of(self, *arrays: np.ndarray | None) -> int | None:
        batch = None
        for arr in arrays:
            if arr is not None and arr.ndim == 2:
                batch = arr.shape[0]
        return batch

    def _begin_tick(self) -> np.ndarray:
        """The buffer for this tick, holding the current beliefs; the step writes the inputs."""
        if self._buffers is None:
            raise DataError(f"{type(self).__name__}: call reset(q0, dq0) before step()")
        v = self._buffers[self._turn]
        v[..., : self._nz] = self._z
        return v

    def _check_tick(self, v: np.ndarray, inputs: dict) -> None:
        """One finiteness check of the whole buffer per tick; the diagnosis only on failure.

        The sum is NaN or inf whenever an entry is (and, rarely, when finite entries overflow:
        then the full check below finds nothing and the tick goes on)."""
        if not math.isfinite(v.sum()) and not np.isfinite(v).all():
            if not np.isfinite(self._z).all():
                raise DataError(
                    f"{type(self).__name__}: the beliefs became NaN or inf; "
                    f"the rates are too large for dt={self.dt}"
                )
            self._raise_nonfinite(inputs, v)

    def _raise_bad_shape(self, inputs: dict) -> None:
        """A step input that does not fit the controller: name it, with the shape it needs."""
        batch = () if self._batch is None else (self._batch,)
        for name, value in inputs.items():
            if value is None and name in ("goal_velocity", "f_ol"):
                continue
            arr = float_array(value, f"{type(self).__name__}.step: input '{name}'")
            try:
                np.broadcast_to(arr, batch + (self.n,))
            except ValueError:
                want = f"[{self.n}]" if self._batch is None else f"[{self.n}] or [{self._batch}, {self.n}]"
                raise DimensionError(
                    f"{type(self).__name__}.step: input '{name}' has shape {arr.shape}; expected "
                    f"{want} (reset() fixed {self.n} joints"
                    + ("" if self._batch is None else f" and a batch of {self._batch}")
                    + ")"
                ) from None
        raise DimensionError(f"{type(self).__name__}.step: the inputs do not fit the controller's shape")

    def _raise_nonfinite(self, inputs: dict, v: np.ndarray) -> None:
        for name, value in inputs.items():
            if value is None:
                continue
            arr = float_array(value, f"{type(self).__name__}.step: input '{name}'")
            if not np.isfinite(arr).all():
                rows = np.flatnonzero(~np.isfinite(arr).all(axis=-1)) if arr.ndim == 2 else []
                where = f" in batch row(s) {', '.join(map(str, rows[:5]))}" if len(rows) else ""
                raise DataError(
                    f"{type(self).__name__}.step: input '{name}' contains NaN or inf{where}; "
                    "the controller's beliefs were left as they were"
                )
        raise DataError(f"{type(self).__name__}.step: an input (or a feed-forward f_ol) gave NaN or inf")

    def _finish_tick(self, v: np.ndarray, z_new: np.ndarray, out: np.ndarray | None = None) -> None:
        """Keep the new beliefs, and this tick's buffer for the read-outs. ``out`` (default the
        beliefs, which hold the u-AIC's action) is this tick's output, checked finite here: the
        one cheap check that a returned action is never NaN or inf."""
        if not math.isfinite((z_new if out is None else out).sum()):
            self._raise_overflow(z_new if out is None else out)
        self._z = z_new
        self._v_used = v
        self._turn = 1 - self._turn
        self._ticks += 1

    def _raise_overflow(self, out: np.ndarray) -> None:
        """Only on failure: the inputs and beliefs were finite, so the product overflowed."""
        if np.isfinite(out).all():
            return  # the sum alone overflowed; every entry is a number
        raise DivergenceError(
            f"{type(self).__name__}: this tick's beliefs or action overflowed to NaN or inf (tick "
            f"{self._ticks}); the states or sensor readings are too large (near 1e308) for float64"
        )

    # -- stability of the tick map ------------------------------------------------------------
    def _rebuild_tick(self, learned: list[str] | None = None) -> None:
        """Build the tick map and check it: finite, and no belief growing tick by tick."""
        self._build_tick()
        if not (np.isfinite(self._T).all() and np.isfinite(self._t0).all()):
            raise DivergenceError(
                f"{type(self).__name__}: the tick map has NaN or inf entries; check the settings"
            )
        radius, entry = self._radius()
        if radius > STABLE_RADIUS:
            self._raise_unstable(radius, entry, learned)

    def _recursion(self) -> np.ndarray:
        """R with z_next = z @ R + (terms of the inputs): the beliefs' own recursion, tick by tick."""
        return self._T[: self._nz, : self._nz]

    def _radius(self) -> tuple[float, int]:
        values, vectors = np.linalg.eig(self._recursion().T)
        k = int(np.argmax(np.abs(values)))
        return float(np.abs(values[k])), int(np.argmax(np.abs(vectors[:, k])))

    def _largest_stable_dt(self) -> float:
        """Bisection on dt (only when building failed): the tick map is rebuilt at each trial dt."""
        saved, low, high = self.dt, 0.0, self.dt
        try:
            for _ in range(30):
                self.dt = 0.5 * (low + high)
                if hasattr(self, "_locate_state"):
                    self._locate_state()  # the u-AIC's prediction map depends on dt
                self._build_tick()
                low, high = (self.dt, high) if self._radius()[0] <= STABLE_RADIUS else (low, self.dt)
        finally:
            self.dt = saved
        return low

    def _raise_unstable(self, radius: float, entry: int, learned: list[str] | None) -> None:
        lay = self.fe.layout
        latent = lay.slot_label(entry) if entry < lay.nz else "a fed-back input"
        if learned:
            shown = ", ".join(
                f"{k}={np.array2string(np.asarray(self.sigma[k]), precision=3)}" for k in learned
            )
            raise DivergenceError(
                f"{type(self).__name__}: precision learning made the tick map unstable (spectral radius "
                f"{radius:.6g} > 1, latent '{latent}'): the learned sensor variances {shown} are too small "
                f"for dt={self.dt}; narrow the learned range (learn_precision=dict(span=...)), "
                "lower the rates, or learn more slowly"
            )
        limit = self._largest_stable_dt()
        raise DivergenceError(
            f"{type(self).__name__}: the tick map grows latent '{latent}' by a factor {radius:.6g} every "
            f"tick at dt={self.dt}: the beliefs would diverge. The largest stable dt with these rates is "
            f"about {limit:.3g} s; use a smaller dt or smaller rates (kappa_mu, kappa_u)"
        )

    # -- precision learning ------------------------------------------------------------------
    def _learn_precision(self, v: np.ndarray, sensors: tuple[tuple[str, str, slice], ...]) -> None:
        """Fold this tick's squared sensory errors into the running estimates; every
        ``every`` ticks, rebuild the graph with the learned variances (see precision.py).
        ``sensors``: (variance name, observed input, belief slice of v) per sensor."""
        rebuild = False
        for key, y, belief in sensors:
            rebuild |= self._learners[key].update((v[..., self._w[y]] - v[..., belief]) ** 2)
        if rebuild:
            for key, _, _ in sensors:
                self.sigma[key] = self._learners[key].held()
            self.graph = self._build_graph()
            self.fe = self.graph.compile()
            self._rebuild_tick(learned=[key for key, _, _ in sensors])

    @property
    def sigma_y(self) -> np.ndarray:
        """The current sensory variances [position, velocity] per joint (learned if enabled)."""
        return np.stack([self.sigma["sigma_y0"], self.sigma["sigma_y1"]])

    # -- read-outs -----------------------------------------------------------------------------
    @property
    def z(self) -> np.ndarray:
        """The packed beliefs after the last tick (see graph.compile().layout)."""
        return self._z

    def beliefs(self) -> dict:
        """The current beliefs by latent name."""
        return self.fe.layout.unpack(self._z)

    def _tick_inputs(self) -> np.ndarray:
        """This tick's packed inputs w (controllers that fold an input into their tick map fill it here)."""
        return self._v_used[..., self._nz :]

    def tick_data(self) -> dict:
        """This tick's inputs by name: the data the graph saw (e.g. for gtsam_check)."""
        return self.fe.layout.unpack(self._tick_inputs(), "data")

    def _whitened_residual(self) -> np.ndarray:
        """This tick's whitened residuals L'r (F = 1/2 |L'r|^2 + const), computed once per tick
        and shared by the read-outs: P is block-diagonal, so a factor's rows are its own term."""
        if self._readout_tick != self._ticks:
            wz, ww, wc = self.fe.whitened_maps(None)
            self._rw = self._z @ wz + self._tick_inputs() @ ww + wc
            self._readout_tick = self._ticks
        return self._rw

    def position_std(self) -> np.ndarray:
        """The standard deviation of each joint's position belief [n]: the square root of the
        diagonal of the Laplace covariance (the inverse Hessian of F). The controllers' graphs are
        affine, so it does not depend on the data: the precisions alone set it."""
        cov = self.fe.covariance(joint=True)
        var = np.diagonal(cov, axis1=-2, axis2=-1)[..., self._position_slice()]
        return np.sqrt(var)

    def _position_slice(self) -> slice:
        raise NotImplementedError  # each controller knows where its position belief sits in z

    @property
    def free_energy(self) -> float | np.ndarray:
        """F at this tick's updated beliefs and this tick's inputs."""
        rw = self._whitened_residual()
        f = 0.5 * np.sum(rw * rw, axis=-1) + self.fe.log_norm
        return float(f) if np.ndim(f) == 0 else f

    @property
    def spe(self) -> np.ndarray:
        """The sensory prediction error eps_y0' Pi_y0 eps_y0 at the updated beliefs."""
        rw = self._whitened_residual()[..., self._sensor_rows]
        return np.sum(rw * rw, axis=-1)
