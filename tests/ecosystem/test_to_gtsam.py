"""fgai.to_gtsam hands a model to GTSAM: its solvers, iSAM2 included, reach our mode."""

import gtsam
import numpy as np
import pytest

import factorgraph_ai as fgai
from factorgraph_ai.models.cli import scalar_uaic_graph


def test_an_affine_graph_becomes_a_gaussian_factor_graph_with_our_mode():
    g = scalar_uaic_graph()
    data = {"y": [0.3], "x_hat": [0.1], "goal": [1.0]}
    problem = fgai.to_gtsam(g, data)
    assert isinstance(problem.graph, gtsam.GaussianFactorGraph) and problem.linear
    assert problem.keys == {"x": [0], "u": [1]}
    got = problem.unpack(problem.graph.optimize())
    want = g.compile().mode(data)
    for name in want:
        np.testing.assert_allclose(got[name], want[name], atol=1e-12)


def _pendulum_smoother(n):
    g = fgai.FactorGraph("pendulum angles seen through sin")
    theta = g.latent("theta", 1, count=n)
    y = g.observed("y", 1, count=n)
    g.gaussian(theta[0], mean=0.0, variance=1.0, name="prior")
    g.gaussian(theta[1:], mean=theta[:-1], variance=0.01, name="walk")
    g.gaussian(
        y,
        mean=fgai.Nonlinear(np.sin, inputs=[theta], jacobian=lambda t: np.cos(t)[..., None]),
        variance=1e-3,
        name="obs",
    )
    return g


def test_a_nonlinear_graph_continues_in_isam2():
    n = 20
    g = _pendulum_smoother(n)
    data = {"y": np.sin(np.linspace(0.0, 0.8, n))[:, None]}
    problem = fgai.to_gtsam(g, data)
    assert isinstance(problem.graph, gtsam.NonlinearFactorGraph) and not problem.linear
    params = gtsam.ISAM2Params()
    params.relinearizeSkip = 1
    params.setRelinearizeThreshold(0.0)  # relinearise every variable at every update
    isam = gtsam.ISAM2(params)
    isam.update(problem.graph, problem.initial)
    for _ in range(20):  # Gauss-Newton steps until the estimate settles
        isam.update()
    got = problem.unpack(isam.calculateEstimate())["theta"]
    want = g.compile().mode(data)["theta"]
    np.testing.assert_allclose(got, want, atol=1e-8)


def test_batched_data_are_refused_with_the_batch_named():
    with pytest.raises(fgai.ModelError, match="batch of 2"):
        fgai.to_gtsam(scalar_uaic_graph(), {"y": [[0.3], [0.4]], "x_hat": [0.1], "goal": [1.0]})
