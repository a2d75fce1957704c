"""The horizon u-AIC: H = 1 is the u-AIC; with no PID prior its plan is an LQR whose first gain
converges to scipy's solve_discrete_are as H grows."""

import numpy as np
import pytest
import scipy.linalg

from factorgraph_ai.models import UAIC, JointDynamics, RoleError, horizon_graph, uaic_horizon


def test_one_step_of_horizon_is_the_uaic_over_a_panda_run():
    from factorgraph_ai.sims import panda
    from factorgraph_ai.sims.panda.controllers import panda_dynamics

    exp = panda.tracking_experiment((1, 2, 3), T=2.0)
    a = panda.run(UAIC(preset="paper-panda"), exp, seed=0)
    b = panda.run(uaic_horizon(1, dynamics=panda_dynamics()), exp, seed=0)
    for key in ("u", "q", "mu", "free_energy", "spe"):
        np.testing.assert_allclose(b[key], a[key], rtol=0, atol=1e-12, err_msg=key)


def test_a_longer_horizon_changes_the_command():
    dyn = JointDynamics(np.diag([1.0, 2.0]), 0.1)
    u = []
    for H in (1, 5):
        ctrl = uaic_horizon(H, preset="paper-2dof", dynamics=dyn).reset([0.0, 0.0])
        u.append(ctrl.step(np.zeros(2), np.zeros(2), np.array([0.1, -0.1]), np.zeros(2)).copy())
    assert np.max(np.abs(u[1] - u[0])) > 1e-3


def _plant():
    """A damped double integrator and a rotor, discretised at h = 0.1 s."""
    dyn = JointDynamics(np.array([[2.0, 0.3], [0.3, 1.0]]), [0.5, 0.2])
    return dyn.discrete(0.1)


def _first_gain(H, A, B, q, r, w):
    """-(d u[0] / d x) of the plan's exact mode, from the compiled control step."""
    sigmas = dict(sigma_y0=1.0, sigma_y1=1.0, sigma_x0=1.0, sigma_x1=1.0, sigma_u=1.0 / r)
    graph = horizon_graph(2, H, A, B, 0.1, sigmas, dict(Kp=0.0, Kd=0.0, Ki=0.0), 1.0 / w, 1.0 / q)
    fe = graph.compile(backend="dense")
    step = fe.conditional_mode(["u", "s"] if H > 1 else ["u"])
    lay = fe.layout
    u0 = np.arange(lay.nz)[lay.z_slices["u"]][:2]
    return -step.MT[lay.z_slices["x"]][:, u0].T


def test_the_plan_is_the_lqr_of_solve_discrete_are_as_the_horizon_grows():
    # the dynamics factors' slack w_k = s[k] - (A s[k-1] + B u[k]) is a second input costed
    # 1/sigma_dyn: the LQR of (A, [B, I]) with R = diag(r, w), state cost q
    A, B = _plant()
    q, r, w = np.array([4.0, 4.0, 1.0, 1.0]), 0.5, 1e3
    B_aug = np.hstack([B, np.eye(4)])
    R_aug = np.diag(np.r_[np.full(2, r), np.full(4, w)])
    P = scipy.linalg.solve_discrete_are(A, B_aug, np.diag(q), R_aug)
    K = np.linalg.solve(R_aug + B_aug.T @ P @ B_aug, B_aug.T @ P @ A)[:2]
    errors = [np.max(np.abs(_first_gain(H, A, B, q[[0, 2]], r, w) - K)) for H in (5, 20, 120)]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-8, errors


def test_a_horizon_of_no_steps_and_bad_dynamics_are_named():
    A, B = _plant()
    sigmas = dict(sigma_y0=1.0, sigma_y1=1.0, sigma_x0=1.0, sigma_x1=1.0, sigma_u=1.0)
    gains = dict(Kp=1.0, Kd=0.0, Ki=0.0)
    with pytest.raises(RoleError, match="H must be a whole number >= 1"):
        horizon_graph(2, 0, A, B, 0.1, sigmas, gains)
    with pytest.raises(RoleError, match=r"A must be \[4, 4\]"):
        horizon_graph(2, 3, A[:2], B, 0.1, sigmas, gains)


def test_predicting_with_the_plans_dynamics_pushes_the_belief_and_the_command():
    dyn = JointDynamics(np.diag([1.0, 2.0]), 0.1)
    ctrl = uaic_horizon(3, preset="paper-2dof", dynamics=dyn, predict_with_dynamics=True).reset([0.1, 0.2])
    A, B = dyn.discrete(1e-3)
    for _ in range(2):
        before = ctrl.beliefs()
        ctrl.step(np.array([0.1, 0.2]), np.zeros(2), np.array([0.3, 0.0]), np.zeros(2))
        expected = A @ before["x"] + B @ before["u"][0]
        np.testing.assert_allclose(ctrl.tick_data()["x_hat"], expected, atol=1e-12)


def test_the_plan_solved_by_the_cores_receding_horizon_gives_the_same_commands():
    from factorgraph_ai.models.horizon_receding import RecedingHorizonUAIC
    from factorgraph_ai.sims import panda
    from factorgraph_ai.sims.panda.controllers import panda_dynamics

    exp = panda.tracking_experiment((1, 2), T=0.3)
    dyn = panda_dynamics()
    a = panda.run(uaic_horizon(5, dynamics=dyn), exp, seed=0)
    b = panda.run(RecedingHorizonUAIC(5, dynamics=dyn), exp, seed=0)
    assert np.max(np.abs(a["u"])) > 0.1
    np.testing.assert_allclose(b["u"], a["u"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b["mu"], a["mu"], rtol=0, atol=1e-12)
