"""fgai.FixedLagSmoother against GTSAM's fixed-lag smoothers on the same problems: a linear
constant-velocity track (IncrementalFixedLagSmoother, means and marginals) and a nonlinear
range-bearing track (BatchFixedLagSmoother solved to convergence, and the incremental one
relinearising every step)."""

import gtsam
import numpy as np
import pytest

import factorgraph_ai as fgai

from .online_oracles import cv_problem, linear_template

LANDMARK = np.array([2.0, 6.0])
R_RB = np.array([[0.05**2, 0.0002], [0.0002, 0.02**2]])


def _linear_gtsam_factors(t, f, c, q, r, m0, p0, y):
    wq, wr, wp = (np.linalg.cholesky(np.linalg.inv(s)).T for s in (q, r, p0))
    unit4, unit2 = gtsam.noiseModel.Unit.Create(4), gtsam.noiseModel.Unit.Create(2)
    zero = gtsam.Values()
    for k in {t, max(t - 1, 0)}:
        zero.insert(k, np.zeros(4))
    graph = gtsam.NonlinearFactorGraph()
    if t == 0:
        graph.add(gtsam.LinearContainerFactor(gtsam.JacobianFactor(0, wp, wp @ m0, unit4), zero))
    else:
        dyn = gtsam.JacobianFactor(t, wq, t - 1, -wq @ f, np.zeros(4), unit4)
        graph.add(gtsam.LinearContainerFactor(dyn, zero))
    graph.add(gtsam.LinearContainerFactor(gtsam.JacobianFactor(t, wr @ c, wr @ y, unit2), zero))
    return graph


def test_linear_track_matches_gtsam_incremental_fixed_lag_smoother():
    f, c, q, r, m0, p0, ys = cv_problem(120, seed=7)
    lag = 10
    sm = fgai.FixedLagSmoother(
        linear_template(f, c, q, r), carry={"x_prev": "x"}, prior={"x": (m0, p0)}, lag=lag
    )
    ifls = gtsam.IncrementalFixedLagSmoother(float(lag))
    for t, y in enumerate(ys):
        sm.update({"y": y})
        values = gtsam.Values()
        values.insert(t, np.zeros(4))
        ifls.update(_linear_gtsam_factors(t, f, c, q, r, m0, p0, y), values, {t: float(t)})
        if t % 10 == 9:
            estimate = ifls.calculateEstimate()
            for k in range(min(lag, t) + 1):
                np.testing.assert_allclose(sm.mean("x", lag=k), estimate.atVector(t - k), atol=1e-9)
                cov = ifls.marginalCovariance(t - k)
                np.testing.assert_allclose(sm.covariance("x", lag=k), cov, atol=1e-9)


def range_bearing(x):
    d = LANDMARK - x[..., :2]
    return np.stack([np.hypot(d[..., 0], d[..., 1]), np.arctan2(d[..., 1], d[..., 0])], axis=-1)


def range_bearing_jacobian(x):
    d = LANDMARK - x[..., :2]
    rho2 = d[..., 0] ** 2 + d[..., 1] ** 2
    rho = np.sqrt(rho2)
    jac = np.zeros(x.shape[:-1] + (2, 4))
    jac[..., 0, 0], jac[..., 0, 1] = -d[..., 0] / rho, -d[..., 1] / rho
    jac[..., 1, 0], jac[..., 1, 1] = d[..., 1] / rho2, -d[..., 0] / rho2
    return jac


def range_bearing_problem(n, seed=11):
    f, _, q, _, _, _, _ = cv_problem(1)
    rng = np.random.default_rng(seed)
    truth = np.zeros((n, 4))
    truth[0] = [0.0, 0.0, 1.0, 0.5]
    for t in range(1, n):
        truth[t] = f @ truth[t - 1] + rng.multivariate_normal(np.zeros(4), q)
    ys = range_bearing(truth) + rng.multivariate_normal(np.zeros(2), R_RB, size=n)
    return f, q, np.array([0.0, 0.0, 1.0, 0.5]), np.diag([0.1, 0.1, 0.2, 0.2]), ys


def range_bearing_template(f, q):
    step = fgai.FactorGraph("range-bearing step")
    xp, x = step.latent("x_prev", 4), step.latent("x", 4)
    y = step.observed("y", 2)
    step.gaussian(x, mean=f @ xp, covariance=q, name="dynamics")
    sensor = fgai.Nonlinear(range_bearing, [x], jacobian=range_bearing_jacobian, name="h")
    step.gaussian(y, mean=sensor, covariance=R_RB, name="range_bearing")
    return step


def _nonlinear_gtsam_factors(t, f, q, m0, p0, y):
    graph = gtsam.NonlinearFactorGraph()
    if t == 0:
        graph.add(gtsam.PriorFactorVector(0, m0, gtsam.noiseModel.Gaussian.Covariance(p0)))
    else:

        def dynamics(this, values, jacobians):
            a, b = values.atVector(this.keys()[0]), values.atVector(this.keys()[1])
            if jacobians is not None:
                jacobians[0], jacobians[1] = -f, np.eye(4)
            return b - f @ a

        graph.add(gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(q), [t - 1, t], dynamics))

    def sensor(this, values, jacobians):
        x = values.atVector(this.keys()[0])
        if jacobians is not None:
            jacobians[0] = range_bearing_jacobian(x)
        return range_bearing(x) - y

    graph.add(gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(R_RB), [t], sensor))
    return graph


def _isam2_params():
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(0.0)  # relinearise every variable at every update
    params.relinearizeSkip = 1
    return params


def _run_both(gtsam_smoother, lag, n, extra_updates=0):
    f, q, m0, p0, ys = range_bearing_problem(n)
    sm = fgai.FixedLagSmoother(
        range_bearing_template(f, q), carry={"x_prev": "x"}, prior={"x": (m0, p0)}, lag=lag
    )
    guess = m0
    worst = 0.0
    for t, y in enumerate(ys):
        sm.update({"y": y})
        assert sm.converged
        values = gtsam.Values()
        values.insert(t, guess)
        gtsam_smoother.update(_nonlinear_gtsam_factors(t, f, q, m0, p0, y), values, {t: float(t)})
        for _ in range(extra_updates):  # iSAM2 takes one Gauss-Newton step per update
            gtsam_smoother.update()
        estimate = gtsam_smoother.calculateEstimate()
        guess = f @ estimate.atVector(t)
        for k in range(min(lag, t) + 1):
            worst = max(worst, float(np.max(np.abs(sm.mean("x", lag=k) - estimate.atVector(t - k)))))
    return worst


@pytest.mark.parametrize("lag", [1, 4, 12])
def test_range_bearing_track_matches_gtsam_incremental_fixed_lag_smoother(lag):
    # iSAM2 iterated to convergence every tick (relinearising everything, 6 more updates):
    # the same marginalisation (at the last solution) and the same fixed linearisation point
    # of the block the marginal touches
    smoother = gtsam.IncrementalFixedLagSmoother(float(lag), _isam2_params())
    assert _run_both(smoother, lag, 60, extra_updates=6) < 1e-6


def test_range_bearing_track_matches_gtsam_batch_solve_before_anything_is_marginalised():
    # a lag longer than the track: nothing leaves, so every tick is the full batch MAP,
    # which GTSAM's BatchFixedLagSmoother (Levenberg-Marquardt to convergence) also reaches
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(200)
    params.setRelativeErrorTol(1e-15)
    params.setAbsoluteErrorTol(1e-15)
    assert _run_both(gtsam.BatchFixedLagSmoother(100.0, params), 100, 40, extra_updates=2) < 1e-6


def test_nonlinear_filter_is_the_iterated_extended_kalman_filter():
    # lag 0: predict through the linear dynamics, then Gauss-Newton on the range-bearing update
    f, q, m0, p0, ys = range_bearing_problem(40)
    sm = fgai.FixedLagSmoother(range_bearing_template(f, q), {"x_prev": "x"}, {"x": (m0, p0)}, lag=0)
    info_r = np.linalg.inv(R_RB)
    m, p = m0, p0
    for t, y in enumerate(ys):
        if t:
            m, p = f @ m, f @ p @ f.T + q
        x, info_p = m.copy(), np.linalg.inv(p)
        for _ in range(50):
            jac = range_bearing_jacobian(x)
            h = info_p + jac.T @ info_r @ jac
            g = info_p @ (x - m) - jac.T @ info_r @ (y - range_bearing(x))
            x = x - np.linalg.solve(h, g)
        jac = range_bearing_jacobian(x)
        m, p = x, np.linalg.inv(info_p + jac.T @ info_r @ jac)
        sm.update({"y": y})
        np.testing.assert_allclose(sm.mean("x"), m, atol=1e-9)
        np.testing.assert_allclose(sm.covariance("x"), p, atol=1e-9)


def test_one_gauss_newton_step_per_tick_is_an_option():
    f, q, m0, p0, ys = range_bearing_problem(30)
    full = fgai.FixedLagSmoother(range_bearing_template(f, q), {"x_prev": "x"}, {"x": (m0, p0)}, lag=5)
    once = fgai.FixedLagSmoother(
        range_bearing_template(f, q), {"x_prev": "x"}, {"x": (m0, p0)}, lag=5, iterations=1
    )
    for y in ys:
        full.update({"y": y})
        once.update({"y": y})
        assert once.iterations_used == 1 and full.iterations_used >= 1
    # one step per tick trails the converged solution a little, yet stays close on a smooth track
    gap = np.abs(once.mean("x") - full.mean("x")).max()
    assert 0 < gap < 0.05


@pytest.mark.parametrize("lag, low, high", [(1, 1e-4, 5e-3), (8, 1e-5, 1e-3)])
def test_gtsam_batch_fixed_lag_smoother_differs_once_states_are_marginalised(lag, low, high):
    # BatchFixedLagSmoother keeps the prior's block at the point where its first
    # Levenberg-Marquardt pass of the update left it, which is not converged (more empty
    # updates still move the estimate), so it parts from the converged answer that the
    # toolkit and the iterated IncrementalFixedLagSmoother share; docs/online.md quotes this
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(200)
    params.setRelativeErrorTol(1e-15)
    params.setAbsoluteErrorTol(1e-15)
    gap = _run_both(gtsam.BatchFixedLagSmoother(float(lag), params), lag, 30, extra_updates=4)
    assert low < gap < high
