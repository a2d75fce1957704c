"""Bad input to the online API gets a named ModelError, and a refused update commits nothing."""

import numpy as np
import pytest

import factorgraph_ai as fgai

from .online_oracles import cv_problem, linear_template

F, C, Q, R, M0, P0, YS = cv_problem(20)


def smoother(lag=3, **kwargs):
    return fgai.FixedLagSmoother(linear_template(F, C, Q, R), {"x_prev": "x"}, {"x": (M0, P0)}, lag, **kwargs)


def test_a_carry_that_names_no_node():
    with pytest.raises(fgai.UnknownNodeError, match="'x_last'"):
        fgai.FixedLagSmoother(linear_template(F, C, Q, R), {"x_last": "x"}, {"x": (M0, P0)}, 2)
    with pytest.raises(fgai.ModelError, match="input, not a latent"):
        fgai.FixedLagSmoother(linear_template(F, C, Q, R), {"x_prev": "y"}, {"x": (M0, P0)}, 2)


def test_a_carry_of_mismatched_dimensions():
    step = fgai.FactorGraph("bad carry")
    xp, x = step.latent("x_prev", 3), step.latent("x", 4)
    step.gaussian(x, mean=np.ones((4, 3)) @ xp, variance=1.0)
    with pytest.raises(fgai.DimensionError, match="'x_prev' <- 'x' joins 3 entries to 4"):
        fgai.FixedLagSmoother(step, {"x_prev": "x"}, {"x": (M0, P0)}, 2)


@pytest.mark.parametrize("lag", [-1, 1.5, "3", True])
def test_a_lag_that_is_not_a_count(lag):
    with pytest.raises(fgai.ModelError, match="lag must be an integer >= 0"):
        smoother(lag=lag)


def test_an_undetermined_window_names_its_node():
    step = linear_template(F, C, Q, R)
    step.latent("v", 2)  # no factor touches it
    with pytest.raises(fgai.IndeterminateError, match="'v'"):
        fgai.FixedLagSmoother(step, {"x_prev": "x"}, {"x": (M0, P0)}, 2)
    # without a prior, two position sensors leave the first tick's velocity free
    with pytest.raises(fgai.IndeterminateError, match="'x' undetermined at the first tick"):
        fgai.FixedLagSmoother(linear_template(F, C, Q, R), {"x_prev": "x"}, {}, 2)


def test_a_bad_prior():
    with pytest.raises(fgai.UnknownNodeError, match="'z'"):
        fgai.FixedLagSmoother(linear_template(F, C, Q, R), {"x_prev": "x"}, {"z": (M0, P0)}, 2)
    with pytest.raises(fgai.NoiseError):
        fgai.FixedLagSmoother(linear_template(F, C, Q, R), {"x_prev": "x"}, {"x": (M0, -P0)}, 2)
    with pytest.raises(fgai.DimensionError, match="expected \\[4\\]"):
        fgai.FixedLagSmoother(linear_template(F, C, Q, R), {"x_prev": "x"}, {"x": (M0[:2], P0)}, 2)


def _state(sm):
    return sm.ticks, sm.window, [sm.mean("x", lag=k).copy() for k in range(sm.window)]


def _assert_unchanged(sm, before):
    after = _state(sm)
    assert after[:2] == before[:2]
    for a, b in zip(after[2], before[2]):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "data, error, match",
    [
        ({}, fgai.DataError, "miss input 'y'"),
        ({"y": [np.nan, 0.0]}, fgai.DataError, "data\\['y'\\] contains NaN or inf"),
        ({"y": [np.inf, 0.0]}, fgai.DataError, "NaN or inf"),
        ({"y": [1.0, 2.0, 3.0]}, fgai.DimensionError, "expected \\[2\\]"),
        ({"y": [1.0, 2.0], "u": 1.0}, fgai.DataError, "unknown key"),
        ({"y": "far"}, fgai.DataError, "text"),
    ],
)
def test_a_refused_update_commits_nothing(data, error, match):
    sm = smoother()
    for y in YS[:6]:
        sm.update({"y": y})
    before = _state(sm)
    with pytest.raises(error, match=match):
        sm.update(data)
    _assert_unchanged(sm, before)
    sm.update({"y": YS[6]})  # and the smoother carries on
    assert sm.ticks == 7


def test_a_refused_fragment_commits_nothing():
    sm = smoother(lag=3)
    for y in YS[:6]:
        sm.update({"y": y})
    before = _state(sm)
    cases = [
        ("q", fgai.UnknownNodeError, "'q' names no window node"),
        ("x_lag4", fgai.ModelError, "4 ticks back"),
        ("x_prev", fgai.UnknownNodeError, "names no window node"),
    ]
    for name, error, match in cases:
        frag = fgai.FactorGraph("bad fragment")
        node = frag.latent(name, 4)
        frag.gaussian(node, mean=np.zeros(4), variance=1.0)
        with pytest.raises(error, match=match):
            sm.update({"y": YS[6]}, extra=frag)
        _assert_unchanged(sm, before)
    fix = fgai.FactorGraph("fix")
    fix.gaussian(fix.observed("z", 4), mean=fix.latent("x", 4), variance=1.0)
    with pytest.raises(fgai.DataError, match="'z'"):
        sm.update({"y": YS[6]}, extra=fix)
    with pytest.raises(fgai.DataError, match="NaN or inf"):
        sm.update({"y": YS[6], "z": [0, 0, np.nan, 0]}, extra=fix)
    _assert_unchanged(sm, before)


def test_a_loop_closure_on_a_nonlinear_template_is_refused():
    step = fgai.FactorGraph("nonlinear step")
    xp, x = step.latent("x_prev", 1), step.latent("x", 1)
    step.gaussian(x, mean=xp, variance=0.1)
    step.gaussian(
        step.observed("y", 1),
        mean=fgai.Nonlinear(np.sin, [x], jacobian=lambda v: np.cos(v)[..., None]),
        variance=0.01,
    )
    sm = fgai.FixedLagSmoother(step, {"x_prev": "x"}, {"x": (0.0, [[1.0]])}, lag=4)
    for y in (0.1, 0.2, 0.3, 0.4):
        sm.update({"y": y})
    before = _state(sm)
    loop = fgai.FactorGraph("loop")
    loop.gaussian(loop.latent("x", 1), mean=loop.latent("x_lag3", 1), variance=1.0)
    with pytest.raises(fgai.ModelError, match="joins ticks 3 apart; on a nonlinear template"):
        sm.update({"y": 0.5}, extra=loop)
    _assert_unchanged(sm, before)


def test_reading_outside_the_window():
    sm = smoother(lag=3)
    with pytest.raises(fgai.DataError, match="no tick yet"):
        sm.mean("x")
    for y in YS[:2]:
        sm.update({"y": y})
    with pytest.raises(fgai.ModelError, match="lags 0..1"):
        sm.mean("x", lag=2)
    with pytest.raises(fgai.UnknownNodeError, match="ask for 'x' with lag \\+ 1"):
        sm.covariance("x_prev")
    with pytest.raises(fgai.UnknownNodeError, match="no window latent 'v'"):
        sm.mean("v")


def test_receding_horizon_refuses_bad_input():
    step = linear_template(F, C, Q, R)
    with pytest.raises(fgai.ModelError, match="horizon must be an integer >= 1"):
        fgai.RecedingHorizon(step, {"x_prev": "x"}, horizon=0)
    with pytest.raises(fgai.UnknownNodeError, match="'u'"):
        fgai.RecedingHorizon(step, {"x_prev": "x"}, horizon=3, action="u")
    rh = fgai.RecedingHorizon(step, {"x_prev": "x"}, horizon=3)
    with pytest.raises(fgai.DataError, match="initial needs exactly"):
        rh.plan({"x": np.zeros(4)}, {"y": np.zeros(2)})
    with pytest.raises(fgai.DimensionError, match="expected \\[2\\] or \\[3, 2\\]"):
        rh.plan(np.zeros(4), {"y": np.zeros((4, 2))})
    with pytest.raises(fgai.DataError, match="misses input 'y'"):
        rh.plan(np.zeros(4), {})
    with pytest.raises(fgai.DataError, match="NaN"):
        rh.plan([0, np.nan, 0, 0], {"y": np.zeros(2)})
