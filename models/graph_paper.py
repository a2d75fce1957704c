"""The paper's u-AIC and AIC re-declared through :class:`GraphController` from their graphs:
the proof that nothing is lost (tests/models/test_graph_controller.py holds them to the
built-in ``UAIC`` and ``AIC`` to 1e-12 over a 2000-tick Panda run).

- u-AIC (paper variant): beliefs ``x`` descend the sensor and prediction terms at kappa_mu,
  starting from the prediction x_hat = [[I, dt I], [0, I]] mu_x (predict-correct); the action
  ``u`` takes its mode of p(u|x) given the updated belief; I is the clamped sum of (goal - mu).
- AIC: ``mu`` descends all of F at kappa_mu (motion term included); the action follows the
  sensors' chain rule at kappa_a (``SensorReflex``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai import DataError

from ._controller import per_joint
from .aic import aic_graph
from .graph_controller import GraphController
from .graph_roles import ActionMode, Descent, Integral, LinearPrediction, SensorReflex
from .presets import resolve_settings
from .settings import AICSettings, UAICSettings
from .uaic import uaic_graph
from .uaic_variants import DEFAULT_PREDICTION

__all__ = ["uaic_as_graph", "aic_as_graph", "euler_prediction"]

_SENSORS = {"y_q": "y_q", "y_dq": "y_dq"}


def euler_prediction(n: int, dt: float) -> np.ndarray:
    """[[I, dt I], [0, I]]: x_hat_{k+1} = F mu_{x,k} (the paper's eq. euler_integration_a)."""
    F = np.eye(2 * n)
    F[:n, n:] = dt * np.eye(n)
    return F


def uaic_as_graph(
    preset: str | None = "paper-panda", torque_limits: ArrayLike | None = None, **settings: Any
) -> GraphController:
    """The u-AIC (paper variant) as a GraphController of ``uaic_graph``; ``settings`` override
    the preset as for ``UAIC`` (sigma_*, Kp, Kd, Ki, kappa_mu, integral_clamp, dt, prediction)."""
    s = resolve_settings(UAICSettings, "UAIC", preset, None, settings)
    if s.variant != "paper":
        raise DataError(
            "uaic_as_graph declares the paper variant; the MATLAB variant's cross term is no graph"
        )
    n, dt = s.n_joints, s.dt
    sigmas = {k: getattr(s, k) for k in ("sigma_y0", "sigma_y1", "sigma_x0", "sigma_x1", "sigma_u")}
    graph = uaic_graph(n, "paper", **sigmas, Kp=s.Kp, Kd=s.Kd, Ki=s.Ki)
    F = euler_prediction(n, dt)
    clamp = s.integral_clamp
    return GraphController(
        graph,
        sensors=_SENSORS,
        actions=("u",),
        inputs={"mu_g": "goal", "mu_g_dot": "goal_velocity"},
        predict={"x_hat": LinearPrediction(F, "x")},
        starts={"x": "x_hat"} if (s.prediction or DEFAULT_PREDICTION) == "predict-correct" else None,
        integral=Integral("I", clamp=clamp, sides=2),
        inference=Descent({"x": np.tile(per_joint(s.kappa_mu, n, "kappa_mu"), 2)}),
        action=ActionMode(),
        dt=dt,
        torque_limits=torque_limits,
    )


def aic_as_graph(
    preset: str | None = "paper-panda", torque_limits: ArrayLike | None = None, **settings: Any
) -> GraphController:
    """The AIC as a GraphController of ``aic_graph`` (settings as for ``AIC``)."""
    s = resolve_settings(AICSettings, "AIC", preset, None, settings)
    n = s.n_joints
    sigmas = {k: getattr(s, k) for k in ("sigma_y0", "sigma_y1", "sigma_mu0", "sigma_mu1")}
    graph = aic_graph(n, s.orders, tau=float(s.tau), **sigmas)
    return GraphController(
        graph,
        sensors=_SENSORS,
        inputs={"mu_g": "goal"},
        inference=Descent({"mu": per_joint(s.kappa_mu, n, "kappa_mu")}),
        action=SensorReflex(s.kappa_a),
        dt=s.dt,
        torque_limits=torque_limits,
    )
