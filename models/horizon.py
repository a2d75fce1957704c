"""A u-AIC with a planning horizon, declared with families and run by :class:`GraphController`.

Beside the u-AIC's belief x (sensors and the prediction prior, as in ``uaic_graph``) the
graph holds H actions u[0..H-1] and H-1 future states s[k] = x_{k+1}, one plan step h apart:

    p(s[0] | x, u[0])        s[0]  ~ N(A x + B u[0], sigma_dyn)          the plant's linearised
    p(s[k] | s[k-1], u[k])   s[k]  ~ N(A s[k-1] + B u[k], sigma_dyn)     dynamics (families)
    p(s[k])                  s[k]  ~ N(F((k+1) h) [mu_g, mu_g'], sigma_ref)   the reference, moved
                                                                          on at the goal velocity
    p(u[0] | x)              u[0]  ~ N(f*(x, mu_g, mu_g'), sigma_u)      the u-AIC's action law
    p(u[k] | s[k-1])         u[k]  ~ N(f*(s[k-1], reference k h ahead), sigma_u)
    optional: p_cc(u) = N(0, sigma_cc) on every u[k]; p(u[k] | u[k-1]) = N(u[k-1], sigma_s), k >= 1

f* = Kp (r_q - q) + Kd (r_q' - q') + Ki I is the u-AIC's PID, I its integral (held over the
plan). The controller solves the plan (actions and future states) for its exact mode given the
updated belief each tick; the graph is affine, so that solve is a precomposed map of the tick's
inputs (the fused tick; "warm-starting" has nothing to iterate), and the command is u[0]
clipped to the torque limits (the limits are a projection of the command, not priors of the plan).

H = 1 is the u-AIC exactly: with one action there are no future states, so the graph holds the
u-AIC's factors alone (u[0]'s only factor is p(u|x)) and u[0] is its mode f*(mu_x) (tested
against ``UAIC`` to 1e-12). With Kp = Kd = Ki = 0 the plan is a finite-horizon LQR (state cost
1/sigma_ref, control cost 1/sigma_u, the dynamics' slack w costed 1/sigma_dyn) whose first
gain converges to scipy's ``solve_discrete_are`` as H grows (tests/models/test_horizon.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

import factorgraph_ai as fgai
from factorgraph_ai import DataError, Expr, checks
from factorgraph_ai.values import finite_array

from ._controller import per_joint
from .graph_controller import GraphController
from .graph_paper import euler_prediction
from .graph_roles import ActionMode, Descent, Integral, LinearPrediction, RoleError
from .presets import resolve_settings
from .settings import UAICSettings
from .uaic_variants import DEFAULT_PREDICTION

__all__ = ["JointDynamics", "horizon_graph", "uaic_horizon", "PLAN_DT", "SIGMA_DYN", "SIGMA_REF"]

#: the plan's own settings: plan step [s], dynamics and reference variances (position, velocity)
PLAN_DT, SIGMA_DYN, SIGMA_REF = 0.01, 1e-6, (1e-4, 1e-2)


@dataclass(frozen=True)
class JointDynamics:
    """q'' = M^-1 (u - D q') about a pose: the plan's model of the plant (gravity and Coriolis
    are left out: the Panda compensates gravity, and the integral takes what is left, as in the
    u-AIC). ``inertia`` [n, n]; ``damping`` per joint or [n, n]."""

    inertia: ArrayLike
    damping: ArrayLike = 0.0

    def discrete(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(A [2n, 2n], B [2n, n]) of x_{k+1} = A x_k + B u_k over h seconds (zero-order hold)."""
        h = positive_seconds(h, "JointDynamics.discrete: the step h")
        M = _inertia(self.inertia)
        n = M.shape[0]
        D = per_joint(self.damping, n, "JointDynamics.damping", allow_matrix=True)
        D = np.diag(D) if D.ndim == 1 else D
        Minv = np.linalg.inv(M)
        cont = np.zeros((3 * n, 3 * n))
        cont[:n, n : 2 * n] = np.eye(n)
        cont[n : 2 * n, n : 2 * n] = -Minv @ D
        cont[n : 2 * n, 2 * n :] = Minv
        hold = scipy.linalg.expm(cont * h)
        return hold[: 2 * n, : 2 * n], hold[: 2 * n, 2 * n :]


def positive_seconds(value: Any, what: str) -> float:
    """A finite number of seconds > 0 (not a bool, nor text), or a DataError naming ``what``."""
    return checks.number(value, f"{what} (s)", 0.0, low_open=True)


def _inertia(value: ArrayLike) -> np.ndarray:
    """The inertia as a finite, symmetric positive definite n x n matrix (a mass matrix is), else a
    DataError: a singular or indefinite one would make M^-1 fail or push the plan the wrong way."""
    M = finite_array(value, "JointDynamics.inertia")
    if M.ndim != 2 or M.shape[0] != M.shape[1] or M.shape[0] == 0:
        raise DataError(f"JointDynamics.inertia must be an n x n matrix, got shape {M.shape}")
    if not np.allclose(M, M.T, rtol=1e-9, atol=0.0):
        raise DataError("JointDynamics.inertia must be symmetric (a mass matrix is)")
    low = float(np.linalg.eigvalsh(M).min())
    if not low > 1e-12 * float(np.abs(M).max()):
        raise DataError(
            f"JointDynamics.inertia must be positive definite (a mass matrix is); its smallest "
            f"eigenvalue is {low:.3g}"
        )
    return M


def _horizon_length(H: Any) -> int:
    return checks.count(H, "the horizon H", 1, error=RoleError)  # of planned actions


def _plan_model(dynamics: Any, plan_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) at the plan step from a JointDynamics, or as given (a pair of arrays)."""
    if isinstance(dynamics, JointDynamics):
        return dynamics.discrete(plan_dt)
    if not (isinstance(dynamics, (tuple, list)) and len(dynamics) == 2):
        raise DataError(
            "dynamics must be a JointDynamics(inertia, damping) or a pair (A, B), "
            f"got {type(dynamics).__name__}"
        )
    return finite_array(dynamics[0], "dynamics A"), finite_array(dynamics[1], "dynamics B")


def _gain(value: np.ndarray, node: Any) -> Any:
    return value @ node if value.ndim == 2 else np.diag(value) @ node


def _pid_matrix(gains: dict, n: int) -> np.ndarray:
    """G [n, 2n] = [Kp, Kd]: f* = G (r - s) + Ki I, with r and s as [q, q']."""
    Kp, Kd = (per_joint(gains[k], n, k, allow_matrix=True) for k in ("Kp", "Kd"))
    return np.hstack([K if K.ndim == 2 else np.diag(K) for K in (Kp, Kd)])


def horizon_graph(
    n: int,
    H: int,
    A: ArrayLike,
    B: ArrayLike,
    plan_dt: float,
    sigmas: dict,
    gains: dict,
    sigma_dyn: ArrayLike = 1e-6,
    sigma_ref: ArrayLike = (1e-4, 1e-2),
    control_cost: ArrayLike | None = None,
    smoothing: ArrayLike | None = None,
) -> fgai.FactorGraph:
    """The horizon u-AIC's graph (module docstring); ``sigmas`` sigma_y0, sigma_y1, sigma_x0,
    sigma_x1, sigma_u; ``gains`` Kp, Kd, Ki (per joint or n x n)."""
    H = _horizon_length(H)
    A, B = finite_array(A, "dynamics A"), finite_array(B, "dynamics B")
    if A.shape != (2 * n, 2 * n) or B.shape != (2 * n, n):
        raise RoleError(
            f"dynamics: A must be [{2 * n}, {2 * n}] and B [{2 * n}, {n}], got {A.shape}, {B.shape}"
        )
    g = fgai.FactorGraph(f"u-AIC, horizon {H}")
    x = g.latent("x", 2 * n)
    u = g.latent("u", n, count=H)
    y_q, y_dq = g.observed("y_q", n), g.observed("y_dq", n)
    x_hat = g.given("x_hat", 2 * n)
    mu_g, mu_g_dot, integral = g.given("mu_g", n), g.given("mu_g_dot", n), g.given("I", n)
    g.gaussian(y_q, mean=x[:n], variance=sigmas["sigma_y0"], name="p(y_q|x)")
    g.gaussian(y_dq, mean=x[n:], variance=sigmas["sigma_y1"], name="p(y_dq|x)")
    var_x = np.concatenate(
        [per_joint(sigmas["sigma_x0"], n, "sigma_x0"), per_joint(sigmas["sigma_x1"], n, "sigma_x1")]
    )
    g.gaussian(x, mean=x_hat, variance=var_x, name="p(x)")
    ki = _gain(per_joint(gains["Ki"], n, "Ki", allow_matrix=True), integral)
    G = _pid_matrix(gains, n)
    goal = fgai.stack([mu_g, mu_g_dot])
    g.gaussian(u[0:1], mean=G @ (goal - x) + ki, variance=sigmas["sigma_u"], name="p(u|x)")
    if H > 1:
        _plan_factors(g, u, x, goal, ki, G, A, B, n, H, plan_dt, sigma_dyn, sigma_ref, sigmas["sigma_u"])
    if control_cost is not None:
        g.gaussian(u, mean=0.0, variance=control_cost, name="p_cc(u)")
    if smoothing is not None and H > 1:
        g.gaussian(u[1:], mean=u[:-1], variance=smoothing, name="p(u[k]|u[k-1])")
    return g


def _plan_factors(
    g, u, x, goal: Expr, ki: Expr, G, A, B, n, H, plan_dt, sigma_dyn, sigma_ref, sigma_u
) -> None:
    """The future states: dynamics, the reference moved on at the goal velocity, the action law."""
    s = g.latent("s", 2 * n, count=H - 1)
    var_dyn = (
        np.broadcast_to(np.asarray(sigma_dyn, float), (2,)).repeat(n) if np.ndim(sigma_dyn) < 2 else sigma_dyn
    )
    g.gaussian(s[0:1], mean=A @ x + B @ u[0:1], variance=var_dyn, name="p(s[0]|x,u[0])")
    if H > 2:
        g.gaussian(s[1:], mean=A @ s[:-1] + B @ u[1 : H - 1], variance=var_dyn, name="p(s[k]|s[k-1],u[k])")
    ahead = np.stack([euler_prediction(n, (k + 1) * plan_dt) for k in range(H - 1)])  # [H-1, 2n, 2n]
    each = 0.0 * s + goal  # the goal once per member (the zero term only pairs it with s)
    each.label = goal.label  # printed as the goal it is
    reference = ahead @ each  # the set point moved on at the goal velocity
    var_ref = np.asarray(sigma_ref, float)
    var_ref = var_ref.repeat(n) if var_ref.shape == (2,) else var_ref
    g.gaussian(s, mean=reference, variance=var_ref, name="p(s[k])")
    g.gaussian(u[1:], mean=G @ (reference - s) + ki, variance=sigma_u, name="p(u[k]|s[k-1])")


def _prediction_rule(n: int, dt: float, dynamics: Any) -> Any:
    """x_hat from the beliefs: the u-AIC's Euler step, or the dynamics over dt with the command."""
    if dynamics is None:
        return LinearPrediction(euler_prediction(n, dt), "x")  # pickles, unlike a lambda
    if not isinstance(dynamics, JointDynamics):
        raise DataError(
            "predict_with_dynamics needs dynamics=JointDynamics(...), not (A, B) at the plan step"
        )
    A, B = dynamics.discrete(dt)
    return lambda b: A @ b["x"] + B @ b["u"][0]


def uaic_horizon(
    H: int = 20,
    *,
    preset: str | None = "paper-panda",
    dynamics: JointDynamics | tuple[ArrayLike, ArrayLike] | None = None,
    plan_dt: float | None = None,
    sigma_dyn: ArrayLike | None = None,
    sigma_ref: ArrayLike | None = None,
    control_cost: ArrayLike | None = None,
    smoothing: ArrayLike | None = None,
    torque_limits: ArrayLike | None = None,
    predict_with_dynamics: bool = False,
    **settings: Any,
) -> GraphController:
    """The horizon u-AIC (module docstring) with the u-AIC's ``preset`` (its paper variant:
    a MATLAB-variant preset, the 2-DOF Table I tuning, keeps its gains and variances) and the
    plant's ``dynamics`` (a :class:`JointDynamics`, or (A, B) already discrete at ``plan_dt``).

    ``predict_with_dynamics``: the prior x_hat is last tick's belief pushed through the plan's
    dynamics over one tick, with the command u[0] (a JointDynamics only), instead of the u-AIC's
    x_hat = [[I, dt I], [0, I]] mu_x, which ignores the action (False keeps H = 1 the u-AIC)."""
    if dynamics is None:
        raise DataError(
            "uaic_horizon needs dynamics=JointDynamics(inertia, damping) (the plant's linearisation)"
        )
    H = _horizon_length(H)
    checks.truth(predict_with_dynamics, "predict_with_dynamics")
    s = resolve_settings(UAICSettings, "UAIC", preset, None, settings)
    n, dt = s.n_joints, s.dt
    plan_dt = PLAN_DT if plan_dt is None else positive_seconds(plan_dt, "uaic_horizon: plan_dt")
    A, B = _plan_model(dynamics, plan_dt)
    sigmas = {k: getattr(s, k) for k in ("sigma_y0", "sigma_y1", "sigma_x0", "sigma_x1", "sigma_u")}
    graph = horizon_graph(
        n, H, A, B, plan_dt, sigmas, {k: getattr(s, k) for k in ("Kp", "Kd", "Ki")},
        sigma_dyn=SIGMA_DYN if sigma_dyn is None else sigma_dyn,
        sigma_ref=SIGMA_REF if sigma_ref is None else sigma_ref,
        control_cost=control_cost, smoothing=smoothing,
    )  # fmt: skip
    predict = _prediction_rule(n, dt, dynamics if predict_with_dynamics else None)
    return GraphController(
        graph,
        sensors={"y_q": "y_q", "y_dq": "y_dq"},
        actions=("u",),
        plan=("s",) if H > 1 else (),
        inputs={"mu_g": "goal", "mu_g_dot": "goal_velocity"},
        predict={"x_hat": predict},
        starts={"x": "x_hat"} if (s.prediction or DEFAULT_PREDICTION) == "predict-correct" else None,
        integral=Integral("I", clamp=s.integral_clamp, sides=2),
        inference=Descent({"x": np.tile(per_joint(s.kappa_mu, n, "kappa_mu"), 2)}),
        action=ActionMode(),
        dt=dt,
        torque_limits=torque_limits,
    )
