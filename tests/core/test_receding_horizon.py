"""fgai.RecedingHorizon: against LQR from the Riccati equations (scipy's discrete ARE and the
finite-horizon recursion written here) on a linear plant with quadratic costs, and against
scipy's least squares on a nonlinear pendulum."""

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are
from scipy.optimize import least_squares

import factorgraph_ai as fgai

DT = 0.1
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[0.0], [DT]])
Q = np.diag([1.0, 0.1])
R = np.array([[0.01]])
W = 1e6  # the dynamics' precision: a soft constraint, an extra input d with cost d' W d


def lqr_template():
    step = fgai.FactorGraph("lqr step")
    xp, u, x = step.latent("x_prev", 2), step.latent("u", 1), step.latent("x", 2)
    goal = step.given("goal", 2)
    step.gaussian(x, mean=A @ xp + B @ u, precision=W * np.eye(2), name="dynamics")
    step.gaussian(x, mean=goal, precision=Q, name="state_cost")
    step.gaussian(u, mean=0.0, precision=R, name="action_cost")
    return step


# the soft dynamics are an LQR with inputs [u, d]: x' = A x + B u + d, cost u'Ru + d'Wd
B_AUG = np.hstack([B, np.eye(2)])
R_AUG = np.block([[R, np.zeros((1, 2))], [np.zeros((2, 1)), W * np.eye(2)]])


def riccati_gain(p):
    return np.linalg.solve(R_AUG + B_AUG.T @ p @ B_AUG, B_AUG.T @ p @ A)[:1]


def finite_horizon_gain(h):
    p = Q  # the last step's state cost is the terminal cost
    for _ in range(h - 1):
        k = np.linalg.solve(R_AUG + B_AUG.T @ p @ B_AUG, B_AUG.T @ p @ A)
        p = Q + A.T @ p @ (A - B_AUG @ k)
    return riccati_gain(p)


def planned_gain(h):
    rh = fgai.RecedingHorizon(lqr_template(), {"x_prev": "x"}, horizon=h, action="u")
    actions = [rh.plan(e, {"goal": np.zeros(2)}).action for e in np.eye(2)]
    return -np.array(actions).T  # u = -K x


@pytest.mark.parametrize("h", [1, 2, 5, 20])
def test_first_action_is_the_finite_horizon_lqr(h):
    np.testing.assert_allclose(planned_gain(h), finite_horizon_gain(h), rtol=1e-9, atol=1e-9)


def test_gains_converge_to_the_discrete_are_lqr_as_the_horizon_grows():
    k_inf = riccati_gain(solve_discrete_are(A, B_AUG, Q, R_AUG))
    gaps = [np.abs(planned_gain(h) - k_inf).max() for h in (5, 20, 80, 300)]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[-1] < 1e-8  # (80 and 300 both sit at rounding)
    # and the soft dynamics are close to the hard-constrained LQR
    k_hard = np.linalg.solve(
        R + B.T @ solve_discrete_are(A, B, Q, R) @ B, B.T @ solve_discrete_are(A, B, Q, R) @ A
    )
    assert np.abs(k_inf - k_hard).max() < 1e-3 * np.abs(k_hard).max()


def test_the_plan_follows_the_dynamics_and_a_per_step_goal():
    rh = fgai.RecedingHorizon(lqr_template(), {"x_prev": "x"}, horizon=30, action="u")
    goals = np.column_stack([np.linspace(0, 1, 30), np.zeros(30)])
    x0 = np.array([0.5, -0.2])
    plan = rh.plan(x0, {"goal": goals})
    x, u = plan.trajectory["x"], plan.trajectory["u"]
    assert x.shape == (30, 2) and u.shape == (30, 1) and plan.iterations == 1 and plan.converged
    previous = np.vstack([x0, x[:-1]])
    np.testing.assert_allclose(x, previous @ A.T + u @ B.T, atol=1e-3)
    np.testing.assert_allclose(plan.action, u[0])


PENDULUM_R = np.array([[0.05]])


def pendulum_dynamics(xp, u):
    theta, omega = xp[..., 0], xp[..., 1]
    return np.stack([theta + DT * omega, omega + DT * (-9.81 * np.sin(theta) + u[..., 0])], axis=-1)


def pendulum_jacobian(xp, u):
    theta = xp[..., 0]
    jx = np.zeros(theta.shape + (2, 2))
    jx[..., 0, 0], jx[..., 0, 1], jx[..., 1, 1] = 1.0, DT, 1.0
    jx[..., 1, 0] = -DT * 9.81 * np.cos(theta)
    ju = np.zeros(theta.shape + (2, 1))
    ju[..., 1, 0] = DT
    return [jx, ju]


def pendulum_template():
    step = fgai.FactorGraph("pendulum step")
    xp, u, x = step.latent("x_prev", 2), step.latent("u", 1), step.latent("x", 2)
    goal = step.given("goal", 2)
    step.gaussian(
        x,
        mean=fgai.Nonlinear(pendulum_dynamics, [xp, u], jacobian=pendulum_jacobian, name="f"),
        precision=1e4 * np.eye(2),
    )
    step.gaussian(x, mean=goal, precision=np.diag([1.0, 0.05]))
    step.gaussian(u, mean=0.0, precision=PENDULUM_R)
    return step


def pendulum_oracle(x0, goal, h):
    """The whole horizon's whitened residuals, minimised by scipy."""

    def residuals(v):
        u, x = v[:h].reshape(h, 1), v[h:].reshape(h, 2)
        prev = np.vstack([x0, x[:-1]])
        dyn = 100.0 * (x - pendulum_dynamics(prev, u))
        cost = (x - goal) * np.sqrt([1.0, 0.05])
        return np.concatenate([dyn.ravel(), cost.ravel(), (np.sqrt(PENDULUM_R[0, 0]) * u).ravel()])

    v0 = np.concatenate([np.zeros(h), np.tile(x0, h)])
    out = least_squares(residuals, v0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return out.x[h:].reshape(h, 2), out.x[:h].reshape(h, 1)


def test_nonlinear_horizon_matches_least_squares_and_warm_starts():
    h, goal = 25, np.array([np.pi / 2, 0.0])
    # Gauss-Newton drops the dynamics' curvature times their (soft) residual, so it converges
    # linearly here: allow many steps
    rh = fgai.RecedingHorizon(pendulum_template(), {"x_prev": "x"}, horizon=h, action="u", iterations=300)
    x0 = np.array([0.1, 0.0])
    plan = rh.plan(x0, {"goal": goal})
    assert plan.converged
    x_ref, u_ref = pendulum_oracle(x0, goal, h)
    np.testing.assert_allclose(plan.trajectory["x"], x_ref, atol=1e-6)
    np.testing.assert_allclose(plan.trajectory["u"], u_ref, atol=1e-6)
    # one tick later, from where the plan said the pendulum would be: the shifted plan is a
    # good start, so Gauss-Newton needs fewer steps than from scratch
    warm = rh.plan(plan.trajectory["x"][0], {"goal": goal})
    rh.reset()
    cold = rh.plan(plan.trajectory["x"][0], {"goal": goal})
    assert warm.converged and cold.converged and warm.iterations < cold.iterations
    np.testing.assert_allclose(warm.trajectory["x"], cold.trajectory["x"], atol=1e-8)
