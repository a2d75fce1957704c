"""fgai.FixedLagSmoother on linear-Gaussian templates: against a Kalman filter and an RTS
smoother written in the tests, a dense batch solve with extra factors, and random
templates and lags (hypothesis)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai

from .online_oracles import batch_least_squares, chain_factors, cv_problem, kalman, linear_template, rts


def smoother(f, c, q, r, m0, p0, lag, control=None):
    step = linear_template(f, c, q, r, control)
    return fgai.FixedLagSmoother(step, carry={"x_prev": "x"}, prior={"x": (m0, p0)}, lag=lag)


@pytest.mark.parametrize("lag", [0, 1, 7, 50])
def test_newest_state_is_the_kalman_filter(lag):
    f, c, q, r, m0, p0, ys = cv_problem(200)
    means, covs, _ = kalman(f, c, q, r, m0, p0, ys)
    sm = smoother(f, c, q, r, m0, p0, lag)
    for t, y in enumerate(ys):
        sm.update({"y": y})
        np.testing.assert_allclose(sm.mean("x"), means[t], rtol=0, atol=1e-9)
        np.testing.assert_allclose(sm.covariance("x"), covs[t], rtol=0, atol=1e-9)
    assert sm.window == lag + 1 and sm.ticks == 200


@pytest.mark.parametrize("lag", [1, 5, 30])
def test_window_is_the_rts_smoother_of_the_data_so_far(lag):
    # marginalisation is exact for linear-Gaussian templates: the window equals the batch
    # smoother over every tick so far, and so the batch smoother on the window with the
    # marginal prior
    f, c, q, r, m0, p0, ys = cv_problem(60, seed=3)
    sm = smoother(f, c, q, r, m0, p0, lag)
    for t, y in enumerate(ys):
        sm.update({"y": y})
        if t % 9 and t != len(ys) - 1:
            continue
        means, covs, preds = kalman(f, c, q, r, m0, p0, ys[: t + 1])
        s_means, s_covs = rts(f, means, covs, preds)
        for k in range(min(lag, t) + 1):
            np.testing.assert_allclose(sm.mean("x", lag=k), s_means[t - k], rtol=0, atol=1e-9)
            np.testing.assert_allclose(sm.covariance("x", lag=k), s_covs[t - k], rtol=0, atol=1e-9)


def test_window_is_the_batch_smoother_on_the_window_with_the_marginal_prior():
    f, c, q, r, m0, p0, ys = cv_problem(40, seed=5)
    lag, t = 6, 39
    sm = smoother(f, c, q, r, m0, p0, lag)
    for y in ys:
        sm.update({"y": y})
    _, _, preds = kalman(f, c, q, r, m0, p0, ys)
    first = t - lag
    prior_mean, prior_cov = preds[first]  # the marginal belief before the window's first data
    window = chain_factors(f, c, q, r, prior_mean, prior_cov, ys[first:])
    mean, cov = batch_least_squares(lag + 1, 4, window)
    for k in range(lag + 1):
        np.testing.assert_allclose(sm.mean("x", lag=k), mean[lag - k], atol=1e-9)
        np.testing.assert_allclose(sm.covariance("x", lag=k), cov[lag - k], atol=1e-9)


def test_given_inputs_may_change_every_tick():
    f, c, q, r, m0, p0, ys = cv_problem(80, seed=2)
    control = np.array([[0.0, 0], [0, 0], [0.1, 0], [0, 0.1]])
    us = np.random.default_rng(9).normal(size=(80, 2))
    means, covs, _ = kalman(f, c, q, r, m0, p0, ys, us, control)
    sm = smoother(f, c, q, r, m0, p0, 4, control)
    for t in range(80):
        sm.update({"y": ys[t], "u": us[t]})
        np.testing.assert_allclose(sm.mean("x"), means[t], atol=1e-9)


@pytest.mark.parametrize("lags", [(0,), (2,), (3, 4), (0, 5), (1, 6)])
def test_extra_factors_on_window_ticks(lags):
    # an occasional measurement of x, a relative one between two neighbouring ticks, or a loop
    # closure between ticks 5 apart, at tick 20, naming ticks in the window; checked against
    # the dense batch solve with that factor, also after the loop has left the window
    f, c, q, r, m0, p0, ys = cv_problem(30, seed=4)
    sm = smoother(f, c, q, r, m0, p0, 6)
    names = [("x" if k == 0 else f"x_lag{k}") for k in lags]
    fragment = fgai.FactorGraph("occasional fix")
    nodes = [fragment.latent(name, 4) for name in names]
    z = fragment.observed("z", 4)
    cov_z = 0.02 * np.eye(4) + 0.005
    mean = nodes[0] if len(nodes) == 1 else nodes[0] - nodes[1]
    fragment.gaussian(z, mean=mean, covariance=cov_z, name="fix")
    z_value = np.array([0.3, -0.2, 0.1, 0.05])
    factors = chain_factors(f, c, q, r, m0, p0, ys)
    for t, y in enumerate(ys):
        if t == 20:
            sm.update({"y": y, "z": z_value}, extra=fragment)
            ticks = tuple(20 - k for k in lags)
            a = np.eye(4) if len(ticks) == 1 else np.hstack([np.eye(4), -np.eye(4)])
            factors.append((ticks, a, z_value, cov_z))
        else:
            sm.update({"y": y})
        if t in (20, 23, 26, 29):
            mean, cov = batch_least_squares(t + 1, 4, [fa for fa in factors if max(fa[0]) <= t])
            for k in range(7):
                np.testing.assert_allclose(sm.mean("x", lag=k), mean[t - k], atol=1e-9)
                np.testing.assert_allclose(sm.covariance("x", lag=k), cov[t - k], atol=1e-9)


def _spd(draw, n):
    a = np.array(draw(st.lists(st.floats(-1, 1), min_size=n * n, max_size=n * n))).reshape(n, n)
    return a @ a.T + 0.2 * np.eye(n)


@st.composite
def templates(draw):
    nx, ny = draw(st.integers(1, 3)), draw(st.integers(1, 2))
    f = np.array(draw(st.lists(st.floats(-1, 1), min_size=nx * nx, max_size=nx * nx))).reshape(nx, nx)
    f = f + np.eye(nx)
    c = np.array(draw(st.lists(st.floats(-2, 2), min_size=ny * nx, max_size=ny * nx))).reshape(ny, nx)
    q, r, p0 = _spd(draw, nx), _spd(draw, ny), _spd(draw, nx)
    lag = draw(st.integers(0, 5))
    steps = draw(st.integers(1, 12))
    seed = draw(st.integers(0, 1000))
    return f, c, q, r, p0, lag, steps, seed


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(templates())
def test_random_templates_and_lags_match_the_kalman_filter_and_rts(case):
    f, c, q, r, p0, lag, steps, seed = case
    rng = np.random.default_rng(seed)
    nx, ny = f.shape[0], c.shape[0]
    m0, ys = rng.normal(size=nx), rng.normal(size=(steps, ny))
    sm = smoother(f, c, q, r, m0, p0, lag)
    for y in ys:
        sm.update({"y": y})
    means, covs, preds = kalman(f, c, q, r, m0, p0, ys)
    s_means, s_covs = rts(f, means, covs, preds)
    for k in range(min(lag, steps - 1) + 1):
        scale = 1.0 + np.abs(s_means[-1 - k]).max()
        np.testing.assert_allclose(sm.mean("x", lag=k), s_means[-1 - k], atol=1e-9 * scale)
        np.testing.assert_allclose(
            sm.covariance("x", lag=k), s_covs[-1 - k], atol=1e-9 * (1 + np.abs(s_covs).max())
        )


_TWIN = """
import json, sys
import numpy as np
from factorgraph_ai import _chain
from tests.core.online_oracles import cv_problem
from tests.core.test_fixed_lag import smoother
f, c, q, r, m0, p0, ys = cv_problem(40)
sm = smoother(f, c, q, r, m0, p0, 5)
for y in ys:
    sm.update({"y": y})
out = [sm.mean("x", lag=k).tolist() + sm.covariance("x", lag=k).ravel().tolist() for k in range(6)]
print(json.dumps({"numpy": _chain.AFFINE_TICK is _chain._affine_tick, "out": out}))
"""


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_numpy_twin_and_compiled_kernels_agree(kernel):
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = dict(os.environ, FACTORGRAPH_AI_KERNEL=kernel)
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run(
        [sys.executable, "-c", _TWIN], env=env, cwd=root, capture_output=True, text=True, check=True
    )
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["numpy"] == (kernel == "numpy")
    f, c, q, r, m0, p0, ys = cv_problem(40)
    means, covs, preds = kalman(f, c, q, r, m0, p0, ys)
    s_means, s_covs = rts(f, means, covs, preds)
    expected = [s_means[-1 - k].tolist() + s_covs[-1 - k].ravel().tolist() for k in range(6)]
    np.testing.assert_allclose(result["out"], expected, atol=1e-9)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 6), st.integers(0, 14), st.data())
def test_random_loop_closures_match_the_batch_solve(lag, when, data):
    # a relative factor between two random window ticks at a random tick, then more ticks
    f, c, q, r, m0, p0, ys = cv_problem(18, seed=when)
    depth = min(lag, when) + 1
    a = data.draw(st.integers(0, depth - 1))
    b = data.draw(st.integers(0, depth - 1).filter(lambda k: k != a))
    sm = smoother(f, c, q, r, m0, p0, lag)
    loop = fgai.FactorGraph("loop")
    names = ["x" if k == 0 else f"x_lag{k}" for k in (a, b)]
    z = loop.observed("z", 4)
    loop.gaussian(z, mean=loop.latent(names[0], 4) - loop.latent(names[1], 4), variance=0.01)
    factors = chain_factors(f, c, q, r, m0, p0, ys)
    z_value = np.array([0.2, -0.1, 0.0, 0.1])
    for t, y in enumerate(ys):
        if t == when:
            sm.update({"y": y, "z": z_value}, extra=loop)
            factors.append(((t - a, t - b), np.hstack([np.eye(4), -np.eye(4)]), z_value, 0.01 * np.eye(4)))
        else:
            sm.update({"y": y})
    mean, cov = batch_least_squares(len(ys), 4, factors)
    for k in range(lag + 1):
        np.testing.assert_allclose(sm.mean("x", lag=k), mean[-1 - k], atol=1e-9)
        np.testing.assert_allclose(sm.covariance("x", lag=k), cov[-1 - k], atol=1e-9)
