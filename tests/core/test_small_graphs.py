"""Issue 19's small-graph work: the faster paths give the numbers of the plain ones, and what
`fgai bench scale` times (both backends, node by node, GTSAM's loop) is the same problem.

No timing is asserted here; the speed figures live in the benchmark."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai
from factorgraph_ai.benchmarks import scale_backends, scale_declaration
from factorgraph_ai.benchmarks.bench_scale import declare, problem


def parse_noise(factor: str, d: int, kind: str, value):
    """The parsed noise of a factor declared with ``kind=value`` (through the public API)."""
    g = fgai.FactorGraph("noise")
    x = g.latent("x", d)
    return g.gaussian(x, name=factor, **{kind: value}).noise


def _spd(seed: int, d: int, scale: float) -> np.ndarray:
    m = np.random.default_rng(seed).normal(size=(d, d))
    return scale * (m @ m.T + 0.5 * np.eye(d))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 12), st.sampled_from([1e-6, 1.0, 1e6]))
def test_a_full_noise_is_parsed_to_its_inverse_and_log_determinant(seed, d, scale):
    cov = _spd(seed, d, scale)
    noise = parse_noise("f", d, "covariance", cov)
    assert np.array_equal(noise.precision, noise.precision.T)
    assert np.allclose(noise.precision @ cov, np.eye(d), atol=1e-8)
    assert np.isclose(noise.logdet_covariance, np.linalg.slogdet(cov)[1], rtol=1e-10, atol=1e-10)
    prec = parse_noise("f", d, "precision", cov)
    assert np.isclose(prec.logdet_covariance, -np.linalg.slogdet(cov)[1], rtol=1e-10, atol=1e-10)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(1e-100, 1e100), min_size=1, max_size=6), st.sampled_from(["variance", "precision"]))
def test_a_diagonal_noise_gives_the_numbers_of_a_factorised_matrix(entries, kind):
    """The diagonal path (no Cholesky or inverse) equals what numpy gives on the matrix."""
    v = np.array(entries)
    noise = parse_noise("f", v.size, kind, v)
    mat = np.diag(v)
    inverse = np.linalg.inv(mat)
    assert np.array_equal(noise.precision, mat if kind == "precision" else inverse)
    logdet = 2.0 * float(np.sum(np.log(np.diag(np.linalg.cholesky(mat)))))
    assert noise.logdet_covariance == (-logdet if kind == "precision" else logdet)


@pytest.mark.parametrize("n", [5, 30])
def test_the_dense_covariance_is_the_inverse_hessian(n):
    """H^-1 from the Cholesky factor (potri, mirrored from its lower triangle) equals inv(H)."""
    fe = declare(n).compile(backend="dense")
    cov = fe.covariance(joint=True)
    assert np.allclose(cov, cov.T, rtol=0, atol=1e-15 * np.max(np.abs(cov)))
    scale = np.max(np.abs(cov))  # H's condition number is about 1e6: 1e-13 of it is rounding
    assert np.allclose(cov, np.linalg.inv(fe.hessian()), rtol=0, atol=1e-11 * scale)


@pytest.mark.parametrize("n", [5, 12, 30])
def test_the_whitened_gram_equals_the_products_through_the_precision(n):
    """Above WHITENED_GRAM_ABOVE rows H, A'PB and A'Pc come from whitened rows; they equal the
    products through the m x m precision (gradient_maps, what a controller reads)."""
    fe = declare(n).compile(backend="dense")
    zz, zw, z0 = fe.maps.latent_maps()
    full = fe.maps.gradient_maps()
    big = fe.m > fe.engine.WHITENED_GRAM_ABOVE
    assert big == (n > 10)
    for ours, through_p in ((zz, full.zz), (zw, full.zw), (z0, full.z0)):
        scale = np.max(np.abs(through_p))
        assert np.allclose(ours, through_p, rtol=0, atol=1e-13 * scale)
        if not big:  # small graphs (every controller's) keep the very same products
            assert np.array_equal(ours, through_p)


@pytest.mark.parametrize("shape", scale_backends.SHAPES)
def test_the_backend_rows_time_the_same_answer_on_both_backends(shape):
    g, data = scale_backends.make(shape, 6)
    dense, sparse = g.compile(backend="dense"), g.compile(backend="sparse")
    md, ms = dense.mode(data)["x"], sparse.mode(data)["x"]
    assert np.allclose(md, ms, rtol=1e-9, atol=1e-9)
    beliefs = {"x": md}
    cd = dense.covariance(data, beliefs=beliefs)["x"]
    cs = sparse.covariance(data, beliefs=beliefs)["x"]
    assert np.allclose(cd, cs, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("shape", scale_backends.SHAPES)
def test_the_backend_rows_bracket_autos_limit(shape):
    """Each shape's sizes hold the last N that auto compiles dense and the first it compiles sparse."""
    picks = [scale_backends.make(shape, n)[0].compile().backend for n in scale_backends.SIZES[shape]]
    assert "dense" in picks and "sparse" in picks
    first_sparse = picks.index("sparse")
    assert all(p == "dense" for p in picks[:first_sparse]) and all(
        p == "sparse" for p in picks[first_sparse:]
    )
    steps = scale_backends.SIZES[shape]
    assert steps[first_sparse] == steps[first_sparse - 1] + 1  # the limit lies between two rows


def test_the_per_node_graph_is_the_family_graph_and_gtsams_loop_its_peer():
    """Node by node, as families, and GTSAM's per-node JacobianFactor loop: one smoother."""
    gtsam = pytest.importorskip("gtsam")
    n = 12
    numbers = problem(n)
    ys = numbers[-1]
    family = declare(n, numbers).compile()
    per_node = scale_declaration.per_node(n, numbers).compile()
    data = {f"y{t}": ys[t] for t in range(n)}
    mode = np.stack([m for m in per_node.mode(data).values()])
    cov = per_node.covariance(data)
    assert np.allclose(mode, family.mode({"y": ys})["x"], rtol=0, atol=1e-10)
    assert np.allclose(
        np.stack([cov[f"x{t}"] for t in range(n)]), family.covariance({"y": ys})["x"], atol=1e-12
    )
    values = scale_declaration.gtsam_linear(n, numbers).optimize()
    assert np.allclose(np.stack([values.at(t) for t in range(n)]), mode, rtol=0, atol=1e-9)
    graph, initial = scale_declaration.gtsam_nonlinear(n, numbers)
    assert graph.size() == 2 * n - 1 and initial.size() == n
    assert isinstance(graph, gtsam.NonlinearFactorGraph)


def test_the_blas_thread_limit_is_restored_after_the_block():
    from threadpoolctl import threadpool_info

    from factorgraph_ai.threads import small_products

    before = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
    with small_products():
        assert all(lib["num_threads"] == 1 for lib in threadpool_info() if lib["user_api"] == "blas")
    assert [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"] == before
