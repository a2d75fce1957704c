"""Hostile input to the online API (found by an independent probe): every bad value gets a named
ModelError, a refused update or read leaves the smoother as it was, and lag=0 stays a Kalman filter."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai

from .online_oracles import cv_problem, linear_template

F, C, Q, R, M0, P0, YS = cv_problem(12)
FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

#: values that are no whole number of ticks (bools, floats, text, containers)
NOT_WHOLE = st.one_of(
    st.booleans(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=3),
    st.none(),
    st.lists(st.integers(), max_size=2),
)


def smoother(lag=3, **kwargs):
    return fgai.FixedLagSmoother(linear_template(F, C, Q, R), {"x_prev": "x"}, {"x": (M0, P0)}, lag, **kwargs)


FILLED = smoother()
for _y in YS[:4]:
    FILLED.update({"y": _y})


@FAST
@given(NOT_WHOLE)
def test_a_read_lag_that_is_no_whole_number_is_named(lag):
    sm = FILLED
    with pytest.raises(fgai.ModelError, match="lag must be a whole number"):
        sm.mean("x", lag=lag)
    with pytest.raises(fgai.ModelError, match="lag must be a whole number"):
        sm.covariance("x", lag=lag)


@FAST
@given(
    st.one_of(
        st.booleans(),
        st.floats(max_value=0.0),
        st.just(float("nan")),
        st.just(float("inf")),
        st.text(max_size=2),
    )
)
def test_a_tolerance_that_is_no_positive_number_is_named(tol):
    with pytest.raises(fgai.ModelError, match="tol .*(> 0|number)"):
        smoother(tol=tol)
    with pytest.raises(fgai.ModelError, match="tol .*(> 0|number)"):
        fgai.RecedingHorizon(linear_template(F, C, Q, R), {"x_prev": "x"}, horizon=3, tol=tol)


def test_a_lag_too_large_for_memory_is_named_not_a_memory_error():
    with pytest.raises(fgai.ModelError, match="lag=1000000000 .* choose a smaller lag"):
        smoother(lag=10**9)


@FAST
@given(st.floats(min_value=1e-320, max_value=1e-309))
def test_a_variance_whose_inverse_overflows_is_a_noise_error(variance):
    g = fgai.FactorGraph("tiny")
    x = g.latent("x", 2)
    with pytest.raises(fgai.NoiseError, match="outside the float64 range"):
        g.gaussian(x, mean=0.0, variance=variance)


@FAST
@given(
    st.one_of(st.sampled_from([float("nan"), float("inf"), -float("inf")]), st.text(max_size=2), st.none()),
    st.integers(0, 3),
)
def test_refused_reads_and_updates_leave_the_window_as_it_was(bad, lag):
    sm = smoother()
    for y in YS[:5]:
        sm.update({"y": y})
    before = [(sm.mean("x", k).copy(), sm.covariance("x", k).copy()) for k in range(sm.window)]
    for call in (lambda: sm.mean("x", lag=bad), lambda: sm.update({"y": [bad, 0.0]})):
        try:
            call()
        except fgai.ModelError:
            pass
    after = [(sm.mean("x", k), sm.covariance("x", k)) for k in range(sm.window)]
    assert all(np.array_equal(a, b) for pa, pb in zip(before, after) for a, b in zip(pa, pb))
    P = sm.covariance("x", lag)
    assert np.array_equal(P, P.T) and np.linalg.eigvalsh(P).min() > 0


@FAST
@given(st.lists(st.floats(-1e6, 1e6), min_size=2, max_size=2), st.integers(1, 15))
def test_lag_zero_is_the_kalman_filter_written_here(offset, ticks):
    sm = smoother(lag=0)
    m, P = M0, P0
    for t, y in enumerate(YS[:ticks] + np.asarray(offset)):
        sm.update({"y": y})
        if t:
            m, P = F @ m, F @ P @ F.T + Q
        K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
        m, P = m + K @ (y - C @ m), (np.eye(len(m)) - K @ C) @ P
        scale = max(1.0, np.abs(m).max())
        assert np.abs(sm.mean("x") - m).max() < 1e-7 * scale
        assert np.abs(sm.covariance("x") - P).max() < 1e-9
        assert sm.window == 1
