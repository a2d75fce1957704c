"""The horizon u-AIC with its plan solved each tick by the core's ``fgai.RecedingHorizon``
(a one-step template chained H-1 steps, solved as a block chain, warm-started from the last
plan shifted one step), beside ``uaic_horizon``'s precomposed map of the same plan.

    step k:  x ~ N(A x_prev + B u, sigma_dyn)              dynamics
             x ~ N(ref_x, sigma_ref)                       the reference (k+1) h ahead
             u ~ N(G (ref_u - x_prev) + Ki I, sigma_u)     the u-AIC's law, k h ahead

The belief (and the integral) come from the u-AIC's estimation (``uaic_as_graph``), its
command is ignored; the command is the plan's first action, clipped to the torque limits. The
plan's last action of ``horizon_graph`` (u[H-1]) has only its prior and moves no state, so it
is left out: the first action is the same. Tests hold its commands to ``uaic_horizon``'s
over a Panda run (tests/models/test_horizon.py). One trial at a time (no batch axis).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

import factorgraph_ai as fgai
from factorgraph_ai import DataError

from ._controller import per_joint, torque_limits_of
from .graph_paper import euler_prediction, uaic_as_graph
from .horizon import PLAN_DT, SIGMA_DYN, SIGMA_REF, JointDynamics, _pid_matrix
from .presets import resolve_settings
from .settings import UAICSettings

__all__ = ["RecedingHorizonUAIC", "plan_step_graph"]


def plan_step_graph(A: np.ndarray, B: np.ndarray, gains: dict, sigma_u: ArrayLike, sigma_dyn: ArrayLike,
                    sigma_ref: ArrayLike) -> fgai.FactorGraph:  # fmt: skip
    """One future step of the horizon u-AIC's plan (the module docstring's template)."""
    n = B.shape[1]
    step = fgai.FactorGraph("horizon u-AIC, one plan step")
    x_prev, u, x = step.latent("x_prev", 2 * n), step.latent("u", n), step.latent("x", 2 * n)
    ref_u, ref_x, integral = step.given("ref_u", 2 * n), step.given("ref_x", 2 * n), step.given("I", n)
    var_dyn = np.broadcast_to(np.asarray(sigma_dyn, float), (2,)).repeat(n)
    var_ref = np.asarray(sigma_ref, float)
    var_ref = var_ref.repeat(n) if var_ref.shape == (2,) else var_ref
    ki = per_joint(gains["Ki"], n, "Ki", allow_matrix=True)
    ki_term = ki @ integral if ki.ndim == 2 else np.diag(ki) @ integral
    step.gaussian(x, mean=A @ x_prev + B @ u, variance=var_dyn, name="dynamics")
    step.gaussian(x, mean=ref_x, variance=var_ref, name="reference")
    step.gaussian(u, mean=_pid_matrix(gains, n) @ (ref_u - x_prev) + ki_term, variance=sigma_u, name="p(u|x)")
    return step


class RecedingHorizonUAIC:
    """The horizon u-AIC (H >= 2) planned by ``fgai.RecedingHorizon`` (module docstring)."""

    uses_velocity_reference = True

    def __init__(
        self,
        H: int = 20,
        *,
        preset: str | None = "paper-panda",
        dynamics: JointDynamics | None = None,
        plan_dt: float = PLAN_DT,
        torque_limits: ArrayLike | None = None,
        **settings: Any,
    ) -> None:
        if not isinstance(dynamics, JointDynamics):
            raise DataError("RecedingHorizonUAIC needs dynamics=JointDynamics(inertia, damping)")
        if isinstance(H, bool) or not isinstance(H, (int, np.integer)) or H < 2:
            raise DataError(f"RecedingHorizonUAIC plans H >= 2 actions (H = 1 is the u-AIC), got {H!r}")
        self.estimator = uaic_as_graph(preset, **settings)
        s = resolve_settings(UAICSettings, "UAIC", preset, None, settings)
        n = s.n_joints
        gains = {k: getattr(s, k) for k in ("Kp", "Kd", "Ki")}
        A, B = dynamics.discrete(float(plan_dt))
        step = plan_step_graph(A, B, gains, s.sigma_u, SIGMA_DYN, SIGMA_REF)
        self.mpc = fgai.RecedingHorizon(step, carry={"x_prev": "x"}, horizon=int(H) - 1, action="u")
        self._ahead = np.stack([euler_prediction(n, k * float(plan_dt)) for k in range(int(H))])
        self.n, self.dt = n, s.dt
        self.torque_limits = torque_limits_of(torque_limits, n)
        self.last_plan: fgai.Plan | None = None

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> RecedingHorizonUAIC:
        if np.ndim(q0) != 1:
            raise DataError("RecedingHorizonUAIC runs one trial at a time: give q0 of shape [n]")
        self.estimator.reset(q0, dq0)
        self.mpc.reset()
        self._u = np.zeros(self.n)
        return self

    def step(
        self, y_q: ArrayLike, y_dq: ArrayLike, goal: ArrayLike, goal_velocity: ArrayLike | None = None
    ) -> np.ndarray:
        self.estimator.step(y_q, y_dq, goal, goal_velocity)  # the belief and the integral
        gv = np.zeros(self.n) if goal_velocity is None else np.asarray(goal_velocity, float)
        ref = self._ahead @ np.concatenate([np.asarray(goal, float), gv])  # [H, 2n]
        x = np.concatenate([self.estimator.mu, self.estimator.mu_p])
        integral = self.estimator.tick_data()["I"]
        self.last_plan = self.mpc.plan(x, {"ref_u": ref[:-1], "ref_x": ref[1:], "I": integral})
        u = np.asarray(self.last_plan.action, dtype=float)  # the action node is set: never None
        self._u = u if self.torque_limits is None else np.clip(u, -self.torque_limits, self.torque_limits)
        return self._u

    @property
    def mu(self) -> np.ndarray:
        return self.estimator.mu

    @property
    def mu_p(self) -> np.ndarray:
        return self.estimator.mu_p

    @property
    def free_energy(self) -> Any:
        """The estimation's F (the u-AIC's graph at this tick); the plan's own is not summed in."""
        return self.estimator.free_energy

    @property
    def spe(self) -> Any:
        return self.estimator.spe
