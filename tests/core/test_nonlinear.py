"""Nonlinear means: Gauss-Newton mode, finite-difference Jacobians, GTSAM CustomFactors."""

import numpy as np
import pytest

import factorgraph_ai as fgai


def arm_graph(jacobian):
    """A planar two-link arm's fingertip observed in Cartesian space."""
    g = fgai.FactorGraph("fingertip")
    q = g.latent("q", 2)
    p = g.observed("p", 2)

    def tip(q):
        return np.stack(
            [
                np.cos(q[..., 0]) + np.cos(q[..., 0] + q[..., 1]),
                np.sin(q[..., 0]) + np.sin(q[..., 0] + q[..., 1]),
            ],
            axis=-1,
        )

    def tip_jac(q):
        s1, c1 = np.sin(q[..., 0]), np.cos(q[..., 0])
        s12, c12 = np.sin(q[..., 0] + q[..., 1]), np.cos(q[..., 0] + q[..., 1])
        return np.stack([np.stack([-s1 - s12, -s12], -1), np.stack([c1 + c12, c12], -1)], -2)

    g.gaussian(
        p,
        mean=fgai.Nonlinear(tip, inputs=[q], jacobian=tip_jac if jacobian else None),
        variance=0.01,
        name="p(p|q)",
    )
    g.gaussian(q, mean=[0.3, 0.5], variance=1.0, name="p(q)")
    return g


@pytest.mark.parametrize("jacobian", [True, False])
def test_nonlinear_mode_matches_gtsam(jacobian):
    g = arm_graph(jacobian)
    data = {"p": [1.2, 1.1]}
    check = fgai.gtsam_check(g, data, init={"q": [0.3, 0.5]})
    tol = 1e-8 if jacobian else 1e-6
    assert check.max_mode_difference < tol and check.max_covariance_difference < tol, str(check)
    assert "CustomFactors" in check.method


def test_printout_says_finite_differences():
    assert "finite differences" in str(arm_graph(False).compile())
    assert "finite differences" not in str(arm_graph(True).compile())


def test_finite_difference_jacobian_is_accurate():
    a, b = arm_graph(True).compile(), arm_graph(False).compile()
    z, w = np.array([0.4, -0.7]), np.array([1.0, 1.0])
    assert np.allclose(a.jacobians(z, w)[0], b.jacobians(z, w)[0], atol=1e-8)


def test_nonlinear_descend_reaches_mode():
    fe = arm_graph(True).compile()
    data = {"p": [1.2, 1.1]}
    mode = fe.mode(data, init={"q": [0.3, 0.5]})
    out = fe.descend({"q": [0.3, 0.5]}, data, rate=1.0, dt=1e-3, steps=20000)
    assert np.allclose(out["q"], mode["q"], atol=1e-6)
