"""The unbiased active inference controller (u-AIC) of the paper, as a factor graph.

    p(y_q | x)     y_q  ~ N(mu, sigma_y0)            sensors see the state only
    p(y_dq | x)    y_dq ~ N(mu', sigma_y1)
    p(x)           x    ~ N(x_hat, [sigma_x0, sigma_x1])   prior from a prediction
    p(u | x)       u    ~ N(f*(mu_x, mu_g), sigma_u)       the goal lives here only
    f* = Kp (mu_g - mu) + Kd (mu_g' - mu') + Ki I            a PID; I kept by the controller

Optional priors on the action, each its own factor: a feed-forward p(u) = N(f_ol, sigma_ol),
a control cost p_cc(u) = N(0, sigma_cc) and smoothing p(u | u_p) = N(u_p, sigma_p).

Two variants, declared with the same toolkit:
- ``variant="paper"``: x = [q, q'] is one latent; x_hat_{k+1} = [[I, I dt], [0, I]] mu_{x,k}
  (eq. euler_integration_a); the belief descends F with rate kappa_mu, no motion term.
  The paper does not say where that descent starts, so it is read two ways:
  ``prediction="belief"`` starts from the belief mu_{x,k} itself, so eps_x = [-dt mu', 0]
  and the prior barely moves the belief (it lags a moving state);
  ``prediction="predict-correct"`` (the default: it matches Table I's u-AIC RMSE, see
  docs/reproduction.md) starts from x_hat, as a Kalman filter's predict and correct steps.
- ``variant="matlab"``: the authors' 2-DOF script. mu carries two generalised orders, so the
  motion term mu += dt mu' is kept; x_hat is the previous tick's belief; the position
  prior's gradient P_mu0 (mu_k - mu_{k-1}) also enters the mu' update (a cross term that is
  not the gradient of any free energy, applied from that factor's compiled gradient); the
  integral is clamped from above only; every right-hand side uses tick-k values.

The action is the exact mode of u given the beliefs (``action="mode"``), or the paper's
gradient flow on mu_u with rate kappa_u (``action="descend"``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

import factorgraph_ai as fgai
from factorgraph_ai import AffineStep, DataError, Expr

from ._controller import Controller, fits_tick, integral_clamp_of, per_joint, torque_limits_of
from ._tick import TickProgram, TickSlots
from .multisensor import MultiSensor
from .precision import make_learners
from .presets import resolve_settings
from .sensors import Sensor, SensorError
from .settings import UAICSettings, setting_names
from .uaic_variants import UAICVariant, variant_named

ACTIONS = ("mode", "descend")
#: How the paper variant reads its prediction step (see the module docstring).
PREDICTIONS = ("belief", "predict-correct")


def _gain(value: ArrayLike, node: Expr) -> Expr:
    """A per-joint gain times an expression, or a full gain matrix @ it."""
    value = np.asarray(value, dtype=float)
    return value @ node if value.ndim == 2 else value * node


def feedforward_pair(feedforward: Any) -> tuple[Any, ArrayLike]:
    """(f_ol, sigma_ol), or a DataError: anything else would fail unpacking, far from the option."""
    if not (isinstance(feedforward, (tuple, list)) and len(feedforward) == 2):
        raise DataError(f"feedforward must be a pair (f_ol, sigma_ol), got {feedforward!r}")
    return feedforward[0], feedforward[1]


def _add_action_priors(
    g: fgai.FactorGraph,
    u: Expr,
    q: Expr,
    dq: Expr,
    feedforward: tuple[Any, ArrayLike] | None,
    control_cost: ArrayLike | None,
    smoothing: ArrayLike | None,
) -> None:
    """The optional priors on the action, each its own factor (see the module docstring)."""
    n = u.dim
    if feedforward is not None:
        f_ol, sigma_ol = feedforward_pair(feedforward)
        if callable(f_ol):
            mean = g.given("u_ol", n)
        else:
            a, b = f_ol if isinstance(f_ol, tuple) else (f_ol, 0.0)
            mean = np.asarray(a, dtype=float) @ fgai.stack([q, dq]) + b
        g.gaussian(u, mean=mean, variance=sigma_ol, name="p(u)")
    if control_cost is not None:
        g.gaussian(u, mean=0.0, variance=control_cost, name="p_cc(u)")
    if smoothing is not None:
        g.gaussian(u, mean=g.given("u_p", n), variance=smoothing, name="p(u|u_p)")


def uaic_graph(
    n_joints: int,
    variant: str = "paper",
    sigma_y0: ArrayLike = 1.0,
    sigma_y1: ArrayLike = 1.0,
    sigma_x0: ArrayLike = 1.0,
    sigma_x1: ArrayLike = 1.0,
    sigma_u: ArrayLike = 1.0,
    Kp: ArrayLike = 1.0,
    Kd: ArrayLike = 0.0,
    Ki: ArrayLike = 0.0,
    feedforward: tuple[Any, ArrayLike] | None = None,
    control_cost: ArrayLike | None = None,
    smoothing: ArrayLike | None = None,
    name: str | None = None,
) -> fgai.FactorGraph:
    """The u-AIC generative model. ``feedforward`` is (f_ol, sigma_ol): f_ol callable makes
    the mean a given input 'u_ol'; f_ol an (A, b) pair or an n x 2n matrix A makes it the
    affine expression A @ mu_x + b inside the graph."""
    n, rule = n_joints, variant_named(variant)
    g = fgai.FactorGraph(name or rule.graph_title)
    state = rule.declare_state(g, n)
    _, q, dq = state
    u = g.latent("u", n)
    y_q, y_dq = g.observed("y_q", n), g.observed("y_dq", n)
    x_hat = g.given("x_hat", 2 * n)
    mu_g, mu_g_dot, integral = g.given("mu_g", n), g.given("mu_g_dot", n), g.given("I", n)
    g.gaussian(y_q, mean=q, variance=sigma_y0, name="p(y_q|x)")
    g.gaussian(y_dq, mean=dq, variance=sigma_y1, name="p(y_dq|x)")
    rule.add_state_prior(g, state, x_hat, sigma_x0, sigma_x1)
    f_star = _gain(Kp, mu_g - q) + _gain(Kd, mu_g_dot - dq) + _gain(Ki, integral)
    g.gaussian(u, mean=f_star, variance=sigma_u, name="p(u|x)")
    _add_action_priors(g, u, q, dq, feedforward, control_cost, smoothing)
    return g


class UAIC(MultiSensor, Controller):
    """The u-AIC. ``UAIC(2, preset="paper-2dof")`` loads the Table I tuning (MATLAB variant).

    ``sensors=[Sensor(...), ...]`` adds sensors beside the joint encoders (see multisensor.py)."""

    uses_velocity_reference = True
    #: the settings' type; presets are instances of it (models/presets.py)
    Settings = UAICSettings
    #: keywords of the constructor that are not settings: how the tick acts, the extension
    #: priors (which change the graph's shape), the torque limits, learning, extra sensors
    RUN_OPTIONS = (
        "action",
        "feedforward",
        "control_cost",
        "smoothing",
        "torque_limits",
        "learn_precision",
        "couple_action_to_state",
        "sensors",
    )

    def __init__(
        self,
        n_joints: int | None = None,
        *,
        preset: str | None = None,
        settings: UAICSettings | None = None,
        action: str = "mode",
        feedforward: tuple[Any, ArrayLike] | None = None,
        control_cost: ArrayLike | None = None,
        smoothing: ArrayLike | None = None,
        torque_limits: ArrayLike | None = None,
        learn_precision: bool | dict = False,
        couple_action_to_state: bool = False,
        sensors: Sequence[Sensor] = (),
        **overrides: Any,
    ) -> None:
        """``overrides``: any field of :class:`UAICSettings` (``Kp=300``, ``variant="matlab"``, ...),
        over the preset's (or ``settings``') values."""
        self.couple_action_to_state = bool(couple_action_to_state)
        self.integral0 = None
        resolved = resolve_settings(
            UAICSettings, "UAIC", preset, settings, dict(overrides, n_joints=n_joints)
        )
        self._take_settings(resolved, action, torque_limits)
        self.extensions: dict[str, Any] = dict(
            feedforward=feedforward, control_cost=control_cost, smoothing=smoothing
        )
        feedforward = None if feedforward is None else feedforward_pair(feedforward)
        self._f_ol = feedforward[0] if feedforward is not None and callable(feedforward[0]) else None
        self._learners = make_learners(
            learn_precision, {"sigma_y0": self.sigma["sigma_y0"], "sigma_y1": self.sigma["sigma_y1"]}
        )
        super().__init__(self._build_graph(), resolved.n_joints, resolved.dt, sensor_factor="p(y_q|x)")
        self._locate_state()
        self._rebuild_tick()
        if sensors:
            self._prepare_sensors(sensors)

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """What ``--set`` and the registry accept: the settings' fields and the run options."""
        return setting_names(cls.Settings) + cls.RUN_OPTIONS

    def _take_settings(self, s: UAICSettings, action: str, torque_limits: ArrayLike | None) -> None:
        """Check the resolved settings and keep them per joint (gains may be full matrices)."""
        n = s.n_joints
        assert n is not None  # resolve_settings checked it
        rule: UAICVariant = variant_named(s.variant)
        if action not in ACTIONS:
            raise DataError(f"action must be one of {ACTIONS}, got {action!r}")
        if s.prediction is not None and s.prediction not in PREDICTIONS:
            raise DataError(f"prediction must be one of {PREDICTIONS}, got {s.prediction!r}")
        self.settings, self.variant, self.action, self._rule = s, s.variant, action, rule
        self.prediction = rule.prediction(s.prediction)
        self.sigma = {
            k: per_joint(getattr(s, k), n, k)
            for k in ("sigma_y0", "sigma_y1", "sigma_x0", "sigma_x1", "sigma_u")
        }
        self.gains = dict(
            Kp=per_joint(s.Kp, n, "Kp", allow_matrix=True),
            Kd=per_joint(s.Kd, n, "Kd", allow_matrix=True),
            Ki=per_joint(s.Ki, n, "Ki", allow_matrix=True),
        )
        self.kappa_mu = per_joint(s.kappa_mu, n, "kappa_mu")
        self.kappa_u = per_joint(s.kappa_u, n, "kappa_u")
        clamp = s.integral_clamp
        self.integral_clamp = integral_clamp_of(clamp, n, "integral_clamp")
        self.torque_limits = torque_limits_of(torque_limits, n)

    def _locate_state(self) -> None:
        """Where q, q' and u sit in the packed beliefs z, and the map z @ predict = [mu + dt mu', mu']."""
        n, lay = self.n, self.fe.layout
        self._q, self._dq = self._rule.state_slices(lay, n)
        self._u = lay.z_slices["u"]
        rows = np.arange(lay.nz)
        self._state = np.r_[rows[self._q], rows[self._dq]]
        predict = np.zeros((lay.nz, 2 * n))
        predict[rows[self._q], np.arange(n)] = 1.0
        predict[rows[self._dq], np.arange(n)] = self.dt
        predict[rows[self._dq], n + np.arange(n)] = 1.0
        self._predict = predict

    def _build_graph(self) -> fgai.FactorGraph:
        n, s, g = self.settings.n_joints, self.sigma, self.gains
        assert n is not None  # resolve_settings checked it
        return uaic_graph(
            n, self.variant, sigma_y0=s["sigma_y0"], sigma_y1=s["sigma_y1"], sigma_x0=s["sigma_x0"],
            sigma_x1=s["sigma_x1"], sigma_u=s["sigma_u"], Kp=g["Kp"], Kd=g["Kd"], Ki=g["Ki"],
            **self.extensions,
        )  # fmt: skip

    def _state_name(self) -> str:
        return self._rule.state_name

    def _descended_terms(self) -> list[str] | None:
        return None if self.couple_action_to_state else self._state_terms()

    def _state_terms(self) -> list[str]:
        """The estimation block's factors: those that do not involve the action."""
        return [f.name for f in self.graph.factors if "u" not in f.node_names()]

    def _build_tick(self) -> None:
        """The whole tick as one affine map of v = [z, w] (see the module docstring), with F
        and the sensor factor's residual folded in (see Controller._readout_maps).

        The state belief descends the gradient of the state terms (sensors and prediction),
        so the action's priors never bias the estimate (the paper's architecture: estimation
        feeds control, not back); ``couple_action_to_state=True`` descends the full dF/dmu_x.
        """
        fe, dt = self.fe, self.dt
        state = self._state_name()
        kappa_x = self._rule.state_rates(self.kappa_mu)
        state_terms = None if self.couple_action_to_state else self._state_terms()
        descent = fe.descent_step(self._scaled_rates({state: kappa_x, "u": 0.0}), dt, terms=state_terms)
        if self._rule.carries_previous_state:
            descent = descent.alongside(self._cross_term())
        mode_u = fe.conditional_mode(["u"])
        if self.action == "descend":
            tick = descent.alongside(fe.descent_step({state: 0.0, "u": self.kappa_u}, dt))
        else:
            tick = self._rule.mode_tick(mode_u, descent)
        step, step0 = tick.fused()
        inputs_of_v = self._plain_inputs()
        if self._rule.folds_prediction:
            # x_hat = z @ predict is linear in z: fold it (and, for predict-correct, the descent's
            # start) into the map instead of writing it each tick
            rows = np.arange(self._nz + fe.layout.nw)[self._w["x_hat"]]
            step = self._prediction_map() @ step
            inputs_of_v[: self._nz, rows - self._nz] = self._predict
            inputs_of_v[rows] = 0.0
        self._install_tick(self._readout_maps(step, step0, inputs_of_v), self._tick_slots())

    def _prediction_map(self) -> np.ndarray:
        """S with [z, w] @ S = the tick's start: x_hat = z @ predict is linear in z, so it is
        folded into the map instead of written each tick; ``predict-correct`` also starts the
        state's descent from x_hat instead of from the belief."""
        size = self._nz + self.fe.layout.nw
        columns = np.arange(size)
        replaced = [columns[self._w["x_hat"]]]
        if self.prediction == "predict-correct":
            replaced.append(self._state)
        S = np.eye(size)
        for cols in replaced:
            S[:, cols] = 0.0
            S[: self._nz, cols] = self._predict
        return S

    def _tick_slots(self) -> TickSlots:
        """Where the tick's inputs, the integral and the command sit (see models/_tick.py)."""
        w = self.fe.layout.w_slices
        clamp_mode = 0 if self.integral_clamp is None else self._rule.clamp_mode
        return TickSlots(
            self.n,
            y_q=w["y_q"].start,
            y_dq=w["y_dq"].start,
            goal=w["mu_g"].start,
            goal_velocity=w["mu_g_dot"].start,
            u_from=self._u,
            accumulate=False,
            integral=w["I"].start,
            integral_of=self._q.start,  # a plain per-tick sum of (mu_g - mu), as in the authors' code
            clamp_mode=clamp_mode,  # the script clamps from above only
            clamp=self.integral_clamp,
            limits=self.torque_limits,
        )

    def _tick_inputs(self) -> np.ndarray:
        w = self._tick.last_inputs()
        if self._rule.folds_prediction:  # the prediction the graph saw, folded into the map
            w[..., self.fe.layout.w_slices["x_hat"]] = self._tick.last_z() @ self._predict
        return w

    def _cross_term(self) -> AffineStep:
        """The script's mu' update also takes -kappa_mu P_mu0 (mu_k - mu_{k-1})."""
        lay = self.fe.layout
        maps = self.fe.maps.gradient_maps(["p(mu)"])
        route = np.zeros((lay.nz, lay.nz))
        rates = lay.rate_vector(self._scaled_rates({"mu": self.kappa_mu, "u": 0.0}))  # see _scaled_rates
        kappa = rates[lay.slot_slices[("mu", 1)]]
        route[lay.slot_slices[("mu", 1)], lay.slot_slices[("mu", 0)]] = np.diag(kappa)
        scale = -self.dt * route
        return AffineStep(np.eye(lay.nz) + (scale @ maps.zz).T, (scale @ maps.zw).T, scale @ maps.z0)

    def _recursion(self) -> np.ndarray:
        """The beliefs' recursion with what the tick feeds back from them (for the stability check
        at build time): the previous action u_p and, in the MATLAB variant, x_hat = last tick's
        state belief, carried as extra state. The integral is left out: it integrates the goal
        error by design, and the plant, not the controller alone, closes that loop."""
        nz, T, rows = self._nz, self._tick.T, np.arange(self._nz)
        M = T[:nz, :nz].copy()
        if "u_p" in self._w:
            M[rows[self._u]] += T[self._w["u_p"], :nz]
        if not self._rule.carries_previous_state:
            return M
        k = self._state.size
        R = np.zeros((nz + k, nz + k))
        R[:nz, :nz] = M
        R[self._state, nz + np.arange(k)] = 1.0
        R[nz:, :nz] = T[self._w["x_hat"], :nz]
        return R

    # -- interface ----------------------------------------------------------------------------
    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> UAIC:
        q0 = self._shape(q0, "q0")
        dq0 = np.zeros_like(q0) if dq0 is None else self._shape(dq0, "dq0")
        batch = self._batch_of(q0, dq0)
        if self._learners is not None and batch is not None:
            raise DataError("precision learning runs one trial at a time; drop the batch axis")
        shape = q0.shape[:-1] if batch is None else (batch,)
        z0 = np.zeros(shape + (self._nz,))
        z0[..., self._q], z0[..., self._dq] = np.broadcast_to(q0, shape + (self.n,)), dq0
        # the integral a run starts from: zero, or ``integral0`` (the authors' Table I script
        # carries each trial's final integral into the next trial)
        start = 0.0 if self.integral0 is None else np.asarray(self.integral0, dtype=float)
        self._allocate(batch, z0, np.broadcast_to(start, shape + (self.n,)))  # u starts at zero
        self._views_for_step()
        # a feed-forward that keeps state across ticks starts afresh
        if self._f_ol is not None and hasattr(self._f_ol, "reset"):
            self._f_ol.reset()
        self._reset_gates(shape)
        return self

    def _views_for_step(self) -> None:
        """Per-turn views the step and the read-outs use every tick."""
        tick, w = self._tick, self._w
        self._mu_views, self._mu_p_views = tick.z_views(self._q), tick.z_views(self._dq)
        self._mu_u_views = tick.z_views(self._u)
        self._integral_views = tick.v_views(w["I"], of="last")
        self._extra_inputs = self._f_ol is not None or "u_p" in w or self._rule.carries_previous_state
        if self._rule.carries_previous_state:  # the script's prior: the belief the last tick started from
            state = slice(int(self._state[0]), int(self._state[-1]) + 1)
            self._x_hat_pairs = list(zip(tick.v_views(w["x_hat"]), tick.v_views(state, of="last")))

    @property
    def integral(self) -> np.ndarray:
        """The integral of (mu_g - mu) after the last tick (``integral0`` or zero before the first)."""
        return self._integral_views[self._tick.turn]

    def step(
        self, y_q: ArrayLike, y_dq: ArrayLike, goal: ArrayLike, goal_velocity: ArrayLike | None = None
    ) -> np.ndarray:
        # the hot path (a Panda ticks at 1 kHz): arrays that fit go straight to the fused tick
        tick = self._begin_tick()
        shape = self._input_shape
        if not fits_tick(shape, y_q, y_dq, goal, goal_velocity):
            inputs = {"y_q": y_q, "y_dq": y_dq, "goal": goal, "goal_velocity": goal_velocity}
            y_q, y_dq, goal, goal_velocity = self._fit_inputs(inputs)
        if TYPE_CHECKING:  # fits_tick or _fit_inputs made them arrays (for mypy only: a hot path)
            y_q, y_dq, goal = cast(np.ndarray, y_q), cast(np.ndarray, y_dq), cast(np.ndarray, goal)
            goal_velocity = cast("np.ndarray | None", goal_velocity)
        if self._extra_inputs:
            self._write_extra_inputs(tick, y_q, y_dq, goal, goal_velocity)
        if self._learners is not None:
            self._learn(self._learning_inputs(tick, self._named(y_q, y_dq, goal, goal_velocity)))
        if not tick.tick(y_q, y_dq, goal, goal_velocity):
            self._raise_nonfinite(self._named(y_q, y_dq, goal, goal_velocity))
        if self.bank is not None:
            self._correct_for_sensors()
        return tick.u_views[tick.turn]

    def _named(
        self, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None
    ) -> dict:
        inputs = {"y_q": y_q, "y_dq": y_dq, "goal": goal, "goal_velocity": goal_velocity}
        if self._f_ol is not None:
            inputs["f_ol"] = self._last_f_ol
        return inputs

    def _write_extra_inputs(
        self, tick: Any, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None
    ) -> None:
        """The inputs the fused tick does not write itself: the feed-forward f_ol (from the
        beliefs the tick starts from), the previous command u_p, the MATLAB variant's x_hat."""
        v, w, turn = tick.now_v(), self._w, tick.turn
        if self._f_ol is not None:
            z = tick.z()
            self._last_f_ol = self._f_ol(z[..., self._q], z[..., self._dq], goal, goal_velocity)
            try:
                v[..., w["u_ol"]] = self._last_f_ol
            except (ValueError, TypeError):
                self._raise_bad_shape(self._named(y_q, y_dq, goal, goal_velocity))
        if "u_p" in w:
            v[..., w["u_p"]] = tick.u_views[turn]
        if self._rule.carries_previous_state:
            x_hat, previous = self._x_hat_pairs[turn]
            x_hat[...] = previous

    def _prepare_sensors(self, sensors: Sequence[Sensor]) -> None:
        """The bank, where the tick starts (the paper variant's prediction), and du/dq of the
        action's mode (the paper variant acts on the updated belief)."""
        if self.action != "mode" or self.couple_action_to_state:
            raise SensorError("extra sensors need action='mode' and couple_action_to_state=False")
        self._attach_sensors(sensors)
        folds = self._rule.folds_prediction  # the paper variant also acts on the updated belief
        self._start_map = self._prediction_map() if folds else None
        mode = self.fe.conditional_mode(["u"]).MT
        self._du_dq = mode[self._q][:, self._u] if folds else None

    def _add_sensors(self, v: np.ndarray, z_new: np.ndarray) -> None:
        """The gates' and extra sensors' gradient terms, at the point the state's descent starts
        from; the command follows the corrected action belief."""
        start = v if self._start_map is None else v @ self._start_map
        dq, _ = self._sensor_terms(start)
        change = -self.dt * self.kappa_mu * dq
        z_new[..., self._q] += change
        if self._du_dq is not None:
            z_new[..., self._u] += change @ self._du_dq
        u = self._tick.u_views[self._tick.turn]
        if self.torque_limits is None:
            u[...] = z_new[..., self._u]
        else:
            np.clip(z_new[..., self._u], -self.torque_limits, self.torque_limits, out=u)

    def _learn(self, v: np.ndarray) -> None:
        self._learn_precision(v, (("sigma_y0", "y_q", self._q), ("sigma_y1", "y_dq", self._dq)))

    def _position_slice(self) -> slice:
        return self._q

    def _belief_slices(self) -> tuple[slice, slice]:
        return self._q, self._dq

    def _fused_only(self) -> bool:
        return super()._fused_only() and not self._extra_inputs

    def compiled_tick(self) -> TickProgram | None:
        """As the base class's; the MATLAB variant's one extra input, x_hat (the belief the last
        tick started from, a copy within the tick's buffers), goes with the program as its
        ``carry`` for the compiled loop to copy before each tick."""
        carries = self._rule.carries_previous_state and self._f_ol is None and "u_p" not in self._w
        if not carries:
            return super().compiled_tick()
        if not super()._fused_only() or not self._tick.allocated:
            return None
        program = self._tick.program(*self._belief_slices())
        state, x_hat = self._state, self._w["x_hat"]
        if program is None or state.size != x_hat.stop - x_hat.start or np.any(np.diff(state) != 1):
            return None
        return dataclasses.replace(program, carry=(int(state[0]), int(x_hat.start), int(state.size)))

    @property
    def mu_u(self) -> np.ndarray:
        return self._mu_u_views[self._tick.turn]
