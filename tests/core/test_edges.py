"""Numbers at the edges (issue 21): a named error or the same answer on both backends, never a
silent NaN, a raw numpy or Python exception, or a factor changed behind the user's back."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai

from .test_backends import pendulum, smoother

BACKENDS = ("dense", "sparse")
outside = st.one_of(st.floats(1e-320, 1e-151), st.floats(1e151, 1e308))


def prior_graph(variance, family: bool):
    g = fgai.FactorGraph("edge")
    x = g.latent("x", 2, count=3) if family else g.latent("x", 2)
    g.gaussian(x, mean=1.0, variance=variance, name="prior")
    return g


@settings(max_examples=30, deadline=None)
@given(outside, st.booleans(), st.sampled_from(["variance", "precision", "sigma_squared"]))
def test_a_noise_outside_the_float64_range_is_refused_by_name(value, family, kind):
    g = fgai.FactorGraph("edge")
    x = g.latent("x", 2, count=3) if family else g.latent("x", 2)
    noise = {"sigma": np.sqrt(value)} if kind == "sigma_squared" else {kind: value}
    with pytest.raises(fgai.NoiseError, match="factor 'prior'.*float64 range"):
        g.gaussian(x, mean=1.0, name="prior", **noise)


@settings(max_examples=20, deadline=None)
@given(st.integers(309, 600), st.sampled_from(["variance", "precision", "covariance"]))
def test_numbers_beyond_float64_are_refused_by_name(exponent, kind):
    g = fgai.FactorGraph("edge")
    x = g.latent("x", 1)
    with pytest.raises(fgai.NoiseError, match=f"factor 'prior'.*{kind}.*float64"):
        g.gaussian(x, mean=1.0, name="prior", **{kind: 10**exponent})


def test_a_per_member_noise_outside_the_range_is_refused_on_a_family():
    g = fgai.FactorGraph("edge")
    x = g.latent("x", 2, count=3)
    variances = np.ones((3, 2))
    variances[1, 0] = 1e-310
    with pytest.raises(fgai.NoiseError, match="1e-310"):
        g.gaussian(x, mean=1.0, variance=variances, name="prior")


@settings(max_examples=30, deadline=None)
@given(st.floats(1e-100, 1e100), st.booleans())
def test_a_noise_inside_the_range_gives_a_finite_mode_on_both_backends(variance, family):
    g = prior_graph(variance, family)
    modes = [g.compile(backend=b).mode({})["x"] for b in BACKENDS]
    covs = [g.compile(backend=b).covariance()["x"] for b in BACKENDS]
    assert all(np.allclose(m, 1.0) for m in modes)
    assert np.allclose(covs[0], covs[1], rtol=1e-9, atol=0)


@settings(max_examples=30, deadline=None)
@given(st.floats(1.0, 1.7e308), st.integers(0, 2**31 - 1))
@example(1.26e308, 138)  # found by CI: the dense backend overflowed where the sparse one solved scaled
@example(1e100, 0)  # just under the scaling threshold, unscaled on both
@example(1.7e308, 0)  # the mode itself is beyond float64: the same error on both
def test_huge_data_give_the_same_mode_or_the_same_error_on_both_backends(scale, seed):
    g, data = smoother(5, seed)
    data = {"y": data["y"] / np.max(np.abs(data["y"])) * scale}
    results = []
    for backend in BACKENDS:
        try:
            results.append(g.compile(backend=backend).mode(data)["x"])
        except fgai.DataError as exc:
            assert "overflowed" in str(exc)
            results.append(None)
    if results[0] is None or results[1] is None:
        assert results[0] is None and results[1] is None
    else:
        assert np.allclose(results[0], results[1], rtol=1e-8, atol=1e-8 * scale)


@pytest.mark.parametrize("scale", [1e200, 1.26e308])
def test_huge_data_are_solved_scaled_by_one_rule_on_both_backends(scale):
    """The mode is linear in the data: scaled data give the scaled mode of the unit data."""
    g, data = smoother(5, 138)
    unit = {"y": data["y"] / np.max(np.abs(data["y"]))}
    for backend in BACKENDS:
        fe = g.compile(backend=backend)
        expected = fe.mode({"y": unit["y"] * 1.0})["x"]
        got = fe.mode({"y": unit["y"] * scale})["x"]
        assert np.all(np.isfinite(got))
        assert np.allclose(got / scale, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("make", [smoother, pendulum], ids=["affine", "nonlinear"])
def test_an_empty_batch_gives_empty_answers(backend, make):
    g, data = make(4)
    fe = g.compile(backend=backend)
    empty = {k: np.zeros((0,) + v.shape) for k, v in data.items()}
    beliefs = {k: np.zeros((0,) + v.shape) for k, v in fe.mode(data).items()}
    assert fe.mode(empty)["x"].shape == (0,) + beliefs["x"].shape[1:]
    assert np.shape(fe.value(beliefs, empty)) == (0,)
    assert fe.gradient(beliefs, empty)["x"].shape[0] == 0
    assert fe.descend(beliefs, empty, 1.0, 1e-3, 2)["x"].shape == beliefs["x"].shape


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("max_iter", [0, -1, 2.5, True, "3"])
def test_mode_refuses_a_count_of_iterations_that_is_not_one_or_more(backend, max_iter):
    g, data = pendulum(3)
    with pytest.raises(fgai.DataError, match="max_iter"):
        g.compile(backend=backend).mode(data, max_iter=max_iter)


def test_joint_covariance_honours_the_memory_limit_its_message_recommends():
    g, data = smoother(50)
    fe = g.compile(backend="sparse")
    fe.FULL_COVARIANCE_LIMIT = 8.0 * 200 * 40  # room for 40 columns of the 200 x 200 inverse
    assert fe.joint_covariance(["x[0]", "x[1]", "x[49]"]).shape == (12, 12)
    with pytest.raises(fgai.CovarianceTooLargeError, match="joint_covariance of 200 entries"):
        fe.joint_covariance(["x"])
    with pytest.raises(fgai.CovarianceTooLargeError, match="joint_covariance"):
        fe.covariance(joint=True)


arrays = st.lists(st.floats(-10, 10), min_size=4, max_size=4)


@settings(max_examples=20, deadline=None)
@given(arrays, arrays, st.floats(0.1, 10))
def test_constants_are_copied_at_declaration(mean, row, variance):
    def declare(m, f, q, c):
        g = fgai.FactorGraph("copies")
        x, y = g.latent("x", 4, count=3), g.observed("y", 2, count=3)
        g.gaussian(x[0], mean=m, covariance=q, name="prior")
        g.gaussian(x[1:], mean=f @ x[:-1] + m, variance=variance, name="dyn")
        g.gaussian(y, mean=c @ x, variance=variance, name="obs")
        return g

    m, f = np.array(mean), np.eye(4) + 0.1 * np.outer(row, row) / (1 + np.dot(row, row))
    q, c = np.eye(4) * variance, np.eye(2, 4) + 0.1
    kept = declare(m.copy(), f.copy(), q.copy(), c.copy())
    g = declare(m, f, q, c)
    for buffer in (m, f, q, c):
        buffer[...] = 7.0  # the user refills the arrays the factors came from
    data = {"y": np.ones((3, 2))}
    for backend in BACKENDS:
        assert np.array_equal(
            g.compile(backend=backend).mode(data)["x"], kept.compile(backend).mode(data)["x"]
        )


def test_gtsam_check_differentiates_a_family_nonlinear_without_jacobian():
    g, data = pendulum(6, jacobian=False)
    check = fgai.gtsam_check(g, data)
    assert check.max_mode_difference < 1e-6, str(check)
    problem = fgai.to_gtsam(g, data)
    assert problem.graph.size() > 0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(1e-3, 1e3), min_size=2, max_size=2), st.sampled_from(BACKENDS))
def test_sigma_is_the_standard_deviation(sigmas, backend):
    g2 = fgai.FactorGraph("v")
    x = g2.latent("x", 1)
    g2.gaussian(x, mean=2.0, sigma=sigmas[0], name="a")
    g2.gaussian(x, mean=-1.0, variance=sigmas[1] ** 2, name="b")
    p = 1 / sigmas[0] ** 2 + 1 / sigmas[1] ** 2
    assert np.allclose(g2.compile(backend=backend).covariance()["x"], 1 / p, rtol=1e-12)
    assert np.allclose(
        g2.compile(backend=backend).mode({})["x"], (2 / sigmas[0] ** 2 - 1 / sigmas[1] ** 2) / p
    )


def test_sigma_matches_gtsam_isotropic_sigma():
    gtsam = pytest.importorskip("gtsam")
    g = fgai.FactorGraph("iso")
    x = g.latent("x", 3)
    g.gaussian(x, mean=np.array([1.0, 2.0, 3.0]), sigma=0.5, name="prior")
    g.gaussian(x, mean=np.zeros(3), sigma=2.0, name="pull")
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorVector(0, np.array([1.0, 2.0, 3.0]), gtsam.noiseModel.Isotropic.Sigma(3, 0.5)))
    graph.add(gtsam.PriorFactorVector(0, np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 2.0)))
    initial = gtsam.Values()
    initial.insert(0, np.zeros(3))
    result = gtsam.GaussNewtonOptimizer(graph, initial).optimize()
    fe = g.compile()
    assert np.allclose(fe.mode({})["x"], result.atVector(0), atol=1e-12)
    assert np.allclose(fe.covariance()["x"], gtsam.Marginals(graph, result).marginalCovariance(0), atol=1e-12)


@pytest.mark.parametrize(
    "noise, error, match",
    [
        (
            {"sigma": 1.0, "variance": 1.0},
            fgai.NoiseError,
            "exactly one of variance=, precision=, covariance=, sigma=",
        ),
        ({}, fgai.NoiseError, "got none"),
        ({"sigma": -0.5}, fgai.NoiseError, "every sigma must be > 0"),
        ({"sigma": 0.0}, fgai.NoiseError, "every sigma must be > 0"),
        ({"sigma": np.eye(2)}, fgai.DimensionError, "give a full matrix as covariance="),
        ({"sigma": "1"}, fgai.NoiseError, "text"),
    ],
)
def test_sigma_errors_name_the_factor(noise, error, match):
    g = fgai.FactorGraph("s")
    x = g.latent("x", 2)
    with pytest.raises(error, match=match):
        g.gaussian(x, mean=0.0, name="f", **noise)
