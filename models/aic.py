"""The active inference controller (AIC) of the paper's Preliminaries, as a factor graph.

Generative model, per joint, in generalised coordinates mu, mu', mu'' (``orders`` of them):

    p(y_q | mu)        y_q  ~ N(mu, sigma_y0)          position sensor
    p(y_dq | mu')      y_dq ~ N(mu', sigma_y1)         velocity sensor
    p(mu' | mu)        mu'  ~ N((mu_g - mu) / tau, sigma_mu0)   goal prior f(mu)
    p(mu'' | mu')      mu'' ~ N(-mu' / tau, sigma_mu1)          its derivative f'(mu')

Beliefs follow ``descend`` (rate kappa_mu, with the motion term D mu). The action is not
in the graph: it follows the chain rule u <- u - dt kappa_a sum_y dF/dy with dy/du = I,
where dF/dy comes from the compiled graph's gradient with respect to its observed inputs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

import factorgraph_ai as fgai
from factorgraph_ai import DataError
from factorgraph_ai.values import finite_array

from ._controller import Controller, fits_tick, per_joint, torque_limits_of
from ._tick import TickSlots
from .multisensor import MultiSensor
from .precision import make_learners
from .presets import resolve_settings
from .sensors import Sensor
from .settings import AICSettings, setting_names


def aic_graph(
    n_joints: int,
    orders: int = 3,
    sigma_y0: ArrayLike = 1.0,
    sigma_y1: ArrayLike = 1.0,
    sigma_mu0: ArrayLike = 1.0,
    sigma_mu1: ArrayLike = 1.0,
    tau: float = 1.0,
    name: str = "AIC",
) -> fgai.FactorGraph:
    if orders < 2:
        raise DataError(f"the AIC needs orders >= 2 (mu and mu' for the two sensors), got {orders}")
    if not tau > 0:
        raise DataError(f"tau must be > 0, got {tau!r}")
    g = fgai.FactorGraph(name)
    mu = g.latent("mu", n_joints, orders=orders)
    y_q = g.observed("y_q", n_joints)
    y_dq = g.observed("y_dq", n_joints)
    mu_g = g.given("mu_g", n_joints)
    g.gaussian(y_q, mean=mu, variance=sigma_y0, name="p(y_q|mu)")
    g.gaussian(y_dq, mean=mu.d(1), variance=sigma_y1, name="p(y_dq|mu')")
    g.gaussian(mu.d(1), mean=(mu_g - mu) / tau, variance=sigma_mu0, name="p(mu'|mu)")
    for k in range(1, orders - 1):  # f^(k) = df/dmu mu^(k) = -mu^(k) / tau
        g.gaussian(
            mu.d(k + 1),
            mean=-mu.d(k) / tau,
            variance=sigma_mu1,
            name=f"p({mu.d(k + 1).label}|{mu.d(k).label})",
        )
    return g


class AIC(MultiSensor, Controller):
    """The AIC. ``AIC(2, preset="paper-2dof")`` loads the Table I tuning; keywords override it
    (any field of :class:`AICSettings`), or ``AIC(settings=AICSettings(...))``.

    ``sensors=[Sensor(...), ...]`` adds sensors beside the joint encoders (see multisensor.py)."""

    #: the settings' type; presets are instances of it (models/presets.py)
    Settings = AICSettings
    #: keywords of the constructor that are not settings (they configure the run, not the model)
    RUN_OPTIONS = ("torque_limits", "learn_precision", "sensors")

    def __init__(
        self,
        n_joints: int | None = None,
        *,
        preset: str | None = None,
        settings: AICSettings | None = None,
        torque_limits: ArrayLike | None = None,
        learn_precision: bool | dict = False,
        sensors: Sequence[Sensor] = (),
        **overrides: Any,
    ) -> None:
        """``overrides``: any field of :class:`AICSettings` (``kappa_mu=100``, ...), over the
        preset's (or ``settings``') values."""
        resolved = resolve_settings(AICSettings, "AIC", preset, settings, dict(overrides, n_joints=n_joints))
        self._take_settings(resolved, torque_limits)
        self._learners = make_learners(
            learn_precision, {"sigma_y0": self.sigma["sigma_y0"], "sigma_y1": self.sigma["sigma_y1"]}
        )
        super().__init__(self._build_graph(), resolved.n_joints, resolved.dt, sensor_factor="p(y_q|mu)")
        self._rebuild_tick()
        self._attach_sensors(sensors)

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """What ``--set`` and the registry accept: the settings' fields and the run options."""
        return setting_names(cls.Settings) + cls.RUN_OPTIONS

    def _take_settings(self, settings: AICSettings, torque_limits: ArrayLike | None) -> None:
        """Keep the resolved settings, the variances and rates per joint."""
        n = settings.n_joints
        assert n is not None  # resolve_settings checked it
        self.settings = settings
        self.orders = settings.orders
        self.sigma = {
            k: per_joint(getattr(settings, k), n, k)
            for k in ("sigma_y0", "sigma_y1", "sigma_mu0", "sigma_mu1")
        }
        self.kappa_mu = per_joint(settings.kappa_mu, n, "kappa_mu")
        self.kappa_a = per_joint(settings.kappa_a, n, "kappa_a")
        self.tau = _one_number(settings.tau, "tau (the sensors' time constant)")
        self.torque_limits = torque_limits_of(torque_limits, n)

    def _build_graph(self) -> fgai.FactorGraph:
        n, s = self.settings.n_joints, self.sigma
        assert n is not None  # resolve_settings checked it
        return aic_graph(
            n, self.orders, sigma_y0=s["sigma_y0"], sigma_y1=s["sigma_y1"], sigma_mu0=s["sigma_mu0"],
            sigma_mu1=s["sigma_mu1"], tau=self.tau,
        )  # fmt: skip

    def _build_tick(self) -> None:
        """One affine map [z, w] -> [z_new, du], both from tick-k values, with F and the
        sensor factor's residual folded in (see Controller._readout_maps)."""
        fe, n, dt = self.fe, self.n, self.dt
        descent = fe.descent_step(self._scaled_rates({"mu": self.kappa_mu}), dt)
        maps = fe.maps.gradient_maps()
        lay = fe.layout
        # sum over the sensors of dF/dy (dy/du taken as the identity)
        pick = np.zeros((lay.nw, n))
        for name in ("y_q", "y_dq"):
            pick[lay.w_slices[name]] = np.eye(n)
        grad_y = np.vstack([maps.wz.T, maps.ww.T]) @ pick
        grad_y0 = maps.w0 @ pick
        step_t, step_0 = descent.fused()
        scale = -dt * self.kappa_a * self._action_rate_scale()
        step = np.hstack([step_t, grad_y * scale])
        step0 = np.concatenate([step_0, grad_y0 * scale])
        w = lay.w_slices
        slots = TickSlots(
            n,
            y_q=w["y_q"].start,
            y_dq=w["y_dq"].start,
            goal=w["mu_g"].start,
            goal_velocity=None,
            u_from=slice(0, n),
            accumulate=True,  # u <- u + du
            limits=self.torque_limits,
        )
        self._install_tick(self._readout_maps(step, step0, self._plain_inputs()), slots)

    # -- interface ----------------------------------------------------------------------------
    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> AIC:
        q0 = self._shape(q0, "q0")
        dq0 = np.zeros_like(q0) if dq0 is None else self._shape(dq0, "dq0")
        batch = self._batch_of(q0, dq0)
        if self._learners is not None and batch is not None:
            raise DataError(
                "precision learning runs one trial at a time (each trial learns its own sigma_y); "
                "drop the batch axis"
            )
        shape = q0.shape[:-1] if batch is None else (batch,)
        orders = [q0, dq0] + [np.zeros_like(q0)] * (self.orders - 2)  # mu = q(0), mu' = dq(0), higher = 0
        z0 = np.concatenate([np.broadcast_to(o, shape + (self.n,)) for o in orders], axis=-1)
        self._allocate(batch, z0)  # u starts at zero
        lay = self.fe.layout
        self._mu_views = self._tick.z_views(lay.slot_slices[("mu", 0)])
        self._mu_p_views = self._tick.z_views(lay.slot_slices[("mu", 1)])
        self._reset_gates(shape)
        return self

    def step(
        self, y_q: ArrayLike, y_dq: ArrayLike, goal: ArrayLike, goal_velocity: ArrayLike | None = None
    ) -> np.ndarray:
        # the hot path (a Panda ticks at 1 kHz): arrays that fit go straight to the fused tick
        tick = self._begin_tick()
        shape = self._input_shape
        if not fits_tick(shape, y_q, y_dq, goal):
            y_q, y_dq, goal = self._fit_inputs({"y_q": y_q, "y_dq": y_dq, "goal": goal})
        if TYPE_CHECKING:  # fits_tick or _fit_inputs made them arrays (for mypy only: a hot path)
            y_q, y_dq, goal = cast(np.ndarray, y_q), cast(np.ndarray, y_dq), cast(np.ndarray, goal)
        if not tick.tick(y_q, y_dq, goal, None):
            self._raise_nonfinite({"y_q": y_q, "y_dq": y_dq, "goal": goal})
        if self.bank is not None:
            self._correct_for_sensors()
        if self._learners is not None:  # after the tick, as the update used the old variances
            self._learn(tick.v_views(slice(0, self._nz + self._nw), of="last")[tick.turn])
        return tick.u_views[tick.turn]

    def _add_sensors(self, v: np.ndarray, z_new: np.ndarray) -> None:
        """The gates' and extra sensors' gradient terms, taken at the tick-k values as the rest:
        on the belief's position (kappa_mu) and, by the chain rule, on the action (kappa_a)."""
        dq, dy = self._sensor_terms(v)
        z_new[..., self._position_slice()] -= self.dt * self.kappa_mu * dq
        u = self._tick.u_views[self._tick.turn]
        u -= self.dt * self.kappa_a * dy
        if self.torque_limits is not None:
            np.clip(u, -self.torque_limits, self.torque_limits, out=u)

    def _learn(self, v: np.ndarray) -> None:
        lay = self.fe.layout
        self._learn_precision(
            v,
            (
                ("sigma_y0", "y_q", lay.slot_slices[("mu", 0)]),
                ("sigma_y1", "y_dq", lay.slot_slices[("mu", 1)]),
            ),
        )

    def _position_slice(self) -> slice:
        return self.fe.layout.slot_slices[("mu", 0)]

    def _belief_slices(self) -> tuple[slice, slice]:
        lay = self.fe.layout
        return lay.slot_slices[("mu", 0)], lay.slot_slices[("mu", 1)]


def _one_number(value: object, what: str) -> float:
    arr = finite_array(value, f"AIC: {what}")
    if arr.ndim != 0:
        raise DataError(f"AIC: {what} must be one number, got shape {arr.shape}")
    return float(arr)
