"""What every controller shares: the tick-by-tick interface, input checks, and the
read-outs (free energy, sensory prediction error) taken from the compiled graph.

A controller's tick is one precomposed affine map of v = [z, w] (its beliefs and this
tick's inputs) built from the compiled free energy, with the read-outs folded in: one
product gives the new beliefs, the command and every factor's whitened residual (see
models/_tick.py). No gradient is ever written by hand here.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai import (
    STABLE_RADIUS,
    DataError,
    DimensionError,
    DivergenceError,
    FactorGraph,
    spectral_radius,
)
from factorgraph_ai.values import finite_array, float_array

from ._state import ViewState
from ._tick import FusedTick, TickMaps, TickProgram, TickSlots

#: the one dtype the fused tick (and its compiled kernel) takes without a conversion
F64 = np.dtype(np.float64)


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


def fits_tick(shape: tuple[int, ...], *arrays: object) -> bool:
    """Whether every array can go to the fused tick as it is: a float64 ndarray of the tick's
    shape (None, an absent optional input, fits). The hot path's test, so it stays this plain."""
    for arr in arrays:
        if arr is None:
            continue
        if type(arr) is not np.ndarray or arr.shape != shape or arr.dtype is not F64:
            return False
    return True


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


def integral_clamp_of(value: ArrayLike | None, n: int, what: str) -> np.ndarray | None:
    """None (no clamp) or a bound >= 0 per joint on the integral: a negative bound would clip the
    integral into an empty range and pin it to the bound's sign, without a word."""
    if value is None:
        return None
    clamp = per_joint(value, n, what)
    if np.any(clamp < 0):
        raise DataError(f"{what} must be >= 0 per joint, got {clamp.tolist()}; pass None for no clamp")
    return clamp


class Controller(ViewState, ABC):
    """Base class: reset(q0, dq0), then step(y_q, y_dq, goal, goal_velocity=None) -> u.

    The arrays step() returns and the beliefs (mu, mu_p, z) are views of the tick's buffers,
    valid until the step after next: copy them to keep them longer. A controller is a value:
    ``copy.copy``, ``copy.deepcopy`` and pickle give an independent controller whose next
    action equals the original's (see models/_state.py)."""

    #: the u-AIC uses a velocity reference; the AIC only the position goal
    uses_velocity_reference = False
    _tick: FusedTick  # built by the subclass's _build_tick (see _install_tick)
    sigma: dict[str, np.ndarray]  # the variances by name (the subclass's _take_settings)
    # per turn, the views of mu and mu' in that turn's buffer (the subclass's reset)
    _mu_views: list[np.ndarray]
    _mu_p_views: list[np.ndarray]

    def __init__(self, graph: FactorGraph, n_joints: int, dt: float, sensor_factor: str) -> None:
        number = isinstance(dt, (int, float, np.integer, np.floating)) and not isinstance(dt, bool)
        if not number or not np.isfinite(dt) or dt <= 0:
            raise DataError(f"dt must be a positive number of seconds, got {dt!r}")
        self.graph = graph
        self.fe = graph.compile()
        self.n = int(n_joints)
        self.dt = float(dt)
        self._sensor_factor = sensor_factor
        lay = self.fe.layout
        self._nz, self._nw = lay.nz, lay.nw
        self._w = {name: slice(lay.nz + sl.start, lay.nz + sl.stop) for name, sl in lay.w_slices.items()}
        self._batch: int | None = None
        self._input_shape: tuple[int, ...] = (self.n,)

    def _view_owners(self) -> list[np.ndarray]:
        tick = self.__dict__.get("_tick")
        return [] if tick is None else [tick.buffers]

    # -- the fused tick ------------------------------------------------------------------------
    def _readout_maps(self, step: np.ndarray, step0: np.ndarray, inputs_of_v: np.ndarray) -> TickMaps:
        """The tick's maps with the read-outs folded in: rw = z_new @ A'L + w @ B'L + cL, where
        z_new = v @ step[:, :nz] + step0[:nz] and w = v @ inputs_of_v (the inputs the graph sees,
        from v), so rw = v @ R + r0 with R and r0 below."""
        nz = self._nz
        wz, ww, wc = self.fe.maps.whitened_maps(None)
        readout = step[:, :nz] @ wz + inputs_of_v @ ww
        readout0 = step0[:nz] @ wz + wc
        rows = self.fe.maps.term_rows(self._sensor_factor)
        return TickMaps(step, step0, readout, readout0, rows, self.fe.log_norm)

    def _plain_inputs(self) -> np.ndarray:
        """v -> w when the graph sees w as it is in v: [0; I]."""
        return np.vstack([np.zeros((self._nz, self._nw)), np.eye(self._nw)])

    def _install_tick(self, maps: TickMaps, slots: TickSlots) -> None:
        """Build the fused tick, or give the one in use its new maps (a rebuilt graph)."""
        if getattr(self, "_tick", None) is None:
            self._tick = FusedTick(self._nz, self._nw, slots, maps)
        else:
            self._tick.set_maps(maps)

    def compiled_tick(self) -> TickProgram | None:
        """This controller's tick for a compiled loop (see :class:`TickProgram`), after reset():
        None when step() does more than the fused tick (a batch, extra sensors or gates,
        precision learning, inputs the tick does not write itself), when the controller does not
        say where its beliefs sit (``_belief_slices``), or when the compiled kernel is off."""
        slices = self._belief_slices()
        if slices is None or not self._tick.allocated or not self._fused_only():
            return None
        return self._tick.program(*slices)

    def _fused_only(self) -> bool:
        """Whether step() is the fused tick alone."""
        return getattr(self, "bank", None) is None and getattr(self, "_learners", None) is None

    def _belief_slices(self) -> tuple[slice, slice] | None:
        """Where mu and mu' sit in z (None: not said, so no compiled loop runs this controller)."""
        return None

    # -- state -------------------------------------------------------------------------------
    def _allocate(self, batch: int | None, z0: np.ndarray, integral0: np.ndarray | None = None) -> None:
        """The tick's buffers for this run (see models/_tick.py)."""
        self._batch = batch
        self._input_shape = (self.n,) if batch is None else (batch, self.n)
        self._tick.allocate(batch, z0, integral0)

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

    def _begin_tick(self) -> FusedTick:
        """The tick, checked to have been reset."""
        tick = self._tick
        if not tick.allocated:
            raise DataError(f"{type(self).__name__}: call reset(q0, dq0) before step()")
        return tick

    def _fit_inputs(self, inputs: dict) -> list:
        """The step's inputs as float arrays of the tick's shape (broadcast views), or a
        DimensionError naming the one that does not fit. The fast path skips this when every
        input already is an array of that shape."""
        out: list[np.ndarray | None] = []
        for name, value in inputs.items():
            if value is None and name in ("goal_velocity", "f_ol"):  # the optional ones
                out.append(None)
                continue
            arr = float_array(value, f"{type(self).__name__}.step: input '{name}'")  # text, None, ragged
            try:
                out.append(np.broadcast_to(arr, self._input_shape))
            except ValueError:
                self._raise_bad_shape(inputs)
        return out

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

    def _raise_nonfinite(self, inputs: dict) -> None:
        """The tick found NaN or inf in v: in the beliefs (the rates are too large), or in an input."""
        if not np.isfinite(self.z).all():
            raise DataError(
                f"{type(self).__name__}: the beliefs became NaN or inf; "
                f"the rates are too large for dt={self.dt}"
            )
        for name, value in inputs.items():
            if value is None:
                continue
            arr = float_array(value, f"{type(self).__name__}.step: input '{name}'")
            if not np.isfinite(arr).all():
                rows: np.ndarray | list[int] = (
                    np.flatnonzero(~np.isfinite(arr).all(axis=-1)) if arr.ndim == 2 else []
                )
                where = f" in batch row(s) {', '.join(map(str, rows[:5]))}" if len(rows) else ""
                raise DataError(
                    f"{type(self).__name__}.step: input '{name}' contains NaN or inf{where}; "
                    "the controller's beliefs were left as they were" + self._diverged_hint()
                )
        raise DivergenceError(
            f"{type(self).__name__}: this tick's beliefs or action overflowed to NaN or inf (tick "
            f"{self._tick.ticks}); the states or sensor readings are too large (near 1e308) for float64"
        )

    def _diverged_hint(self) -> str:
        """When the last command was huge, readings that turn NaN come from a plant it threw off."""
        last = np.abs(np.asarray(self.u, dtype=float))
        peak = float(np.max(last)) if last.size and np.isfinite(last).all() else float("inf")
        if peak < 1e6:
            return ""
        return (
            f" (the last command reached {peak:.3g} N m: a plant driven by it diverges; "
            "check the gains and variances, e.g. a --set value)"
        )

    # -- stability of the tick map ------------------------------------------------------------
    def _rebuild_tick(self, learned: list[str] | None = None) -> None:
        """Build the tick map and check it: finite, and no belief growing tick by tick."""
        self._build_tick()
        if not (np.isfinite(self._tick.T).all() and np.isfinite(self._tick.t0).all()):
            raise DivergenceError(
                f"{type(self).__name__}: the tick map has NaN or inf entries; check the settings"
            )
        radius, entry = self._radius()
        if radius > STABLE_RADIUS:
            self._raise_unstable(radius, entry, learned)

    def _recursion(self) -> np.ndarray:
        """R with z_next = z @ R + (terms of the inputs): the beliefs' own recursion, tick by tick."""
        return self._tick.T[: self._nz, : self._nz]

    def _radius(self) -> tuple[float, int]:
        return spectral_radius(self._recursion().T)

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
        learners = self._learners
        assert learners is not None  # only a controller that learns its precisions comes here
        rebuild = False
        for key, y, belief in sensors:
            rebuild |= learners[key].update((v[..., self._w[y]] - v[..., belief]) ** 2)
        if rebuild:
            if self._configured_curvature is None:  # the graph as configured, before any learning
                self._configured_curvature = self._curvature()
            for key, _, _ in sensors:
                self.sigma[key] = learners[key].held()
            self.graph = self._build_graph()
            self.fe = self.graph.compile()
            self._rebuild_tick(learned=[key for key, _, _ in sensors])

    def _learning_inputs(self, tick: FusedTick, inputs: dict) -> np.ndarray:
        """This tick's v with the sensors written and checked, for a learner to read before the
        tick runs (the tick writes them again: the same values)."""
        v = tick.now_v()
        v[..., self._w["y_q"]] = inputs["y_q"]
        v[..., self._w["y_dq"]] = inputs["y_dq"]
        if not np.isfinite(v[..., : self._nz]).all() or not all(
            np.isfinite(x).all() for x in inputs.values() if x is not None
        ):
            self._raise_nonfinite(inputs)
        return v

    #: the curvature of the descended terms per entry of z as configured (kept at the first rebuild)
    _configured_curvature: np.ndarray | None = None
    _learners: dict | None = None

    def _descended_terms(self) -> list[str] | None:
        """The factors the beliefs descend (None: all of F); the u-AIC's state descends its own."""
        return None

    def _curvature(self) -> np.ndarray:
        """The diagonal of the descended terms' Hessian d2F/dz2, per entry of z."""
        return np.diagonal(self.fe.maps.gradient_maps(self._descended_terms()).zz).copy()

    def _scaled_rates(self, rates: dict) -> dict:
        """The descent's rates, per unit of the configured precision once a variance is learned.

        An explicit gradient step moves a belief by dt x rate x curvature of its error; it is
        stable only while that product stays below 2 (for one belief; the tick map's spectral
        radius says it in general). Learning a variance below its configuration raises the
        curvature (the paper presets configure 1 where the encoders' noise is 1e-6: a factor
        of 1e6), so the fixed rates of the configuration overshoot and the tick map crosses
        radius 1. Each rate is therefore scaled by configured / current curvature on its
        entry (a diagonal preconditioner): the step the configuration gave is kept, and what
        learning changes is how the step is shared between the sensors and the priors. With
        nothing learned yet the rates are the configured ones exactly."""
        if self._configured_curvature is None:
            return rates
        lay = self.fe.layout
        current = self._curvature()
        scale = np.where(current > 0.0, self._configured_curvature / np.maximum(current, 1e-300), 1.0)
        vector = lay.rate_vector(rates) * scale
        return {name: vector[lay.z_slices[name]] for name in rates}

    def _action_rate_scale(self) -> np.ndarray | float:
        """The AIC's action descends dF/du = sum_y dF/dy (dy/du = I), whose curvature is
        Pi_y0 + Pi_y1: its rate is scaled as the beliefs' are (configured / learned)."""
        if self._configured_curvature is None or self._learners is None:
            return 1.0
        learners = self._learners
        configured = sum(1.0 / learners[k].configured for k in ("sigma_y0", "sigma_y1"))
        learned = 1.0 / np.asarray(self.sigma["sigma_y0"]) + 1.0 / np.asarray(self.sigma["sigma_y1"])
        return configured / learned

    @property
    def sigma_y(self) -> np.ndarray:
        """The current sensory variances [position, velocity] per joint (learned if enabled)."""
        return np.stack([self.sigma["sigma_y0"], self.sigma["sigma_y1"]])

    # -- read-outs -----------------------------------------------------------------------------
    @property
    def z(self) -> np.ndarray:
        """The packed beliefs after the last tick (see graph.compile().layout)."""
        return self._tick.z()

    @property
    def u(self) -> np.ndarray:
        """The last command (zero after reset)."""
        return self._tick.u_views[self._tick.turn]

    @property
    def mu(self) -> np.ndarray:
        """The position belief after the last tick (views set up by the subclass's reset)."""
        return self._mu_views[self._tick.turn]

    @property
    def mu_p(self) -> np.ndarray:
        """The velocity belief after the last tick."""
        return self._mu_p_views[self._tick.turn]

    def beliefs(self) -> dict:
        """The current beliefs by latent name."""
        return self.fe.layout.unpack(self.z)

    def _tick_inputs(self) -> np.ndarray:
        """The last tick's packed inputs w (a controller that folds an input into its map fills it here)."""
        return self._tick.last_inputs()

    def tick_data(self) -> dict:
        """This tick's inputs by name: the data the graph saw (e.g. for gtsam_check)."""
        return self.fe.layout.unpack(self._tick_inputs(), "data")

    def position_std(self) -> np.ndarray:
        """The standard deviation of each joint's position belief [n]: the square root of the
        diagonal of the Laplace covariance (the inverse Hessian of F). The controllers' graphs are
        affine, so it does not depend on the data: the precisions alone set it."""
        cov = self.fe.covariance(joint=True)
        assert isinstance(cov, np.ndarray)  # joint=True: the one matrix, not per-latent blocks
        var = np.diagonal(cov, axis1=-2, axis2=-1)[..., self._position_slice()]
        return np.sqrt(var)

    @abstractmethod
    def _position_slice(self) -> slice:
        """Where the position belief sits in the packed beliefs z (each controller's own layout)."""

    @abstractmethod
    def _build_graph(self) -> FactorGraph:
        """The controller's generative model with its current settings (rebuilt by precision learning)."""

    @abstractmethod
    def _build_tick(self) -> None:
        """Compose the tick's maps from the compiled graph and install them (``_install_tick``)."""

    @property
    def free_energy(self) -> float | np.ndarray:
        """F at this tick's updated beliefs and this tick's inputs (computed by the tick itself)."""
        tick = self._tick
        if tick.batch is None:
            return float(tick.readout_views[tick.turn][0])
        return tick.readouts()[..., 0]

    @property
    def spe(self) -> float | np.ndarray:
        """The sensory prediction error eps_y0' Pi_y0 eps_y0 at the updated beliefs."""
        tick = self._tick
        if tick.batch is None:
            return float(tick.readout_views[tick.turn][1])
        return tick.readouts()[..., 1]
