"""The two backends behind FreeEnergy: the same answers, the controllers' maps on dense affine
graphs only, the symbolic analysis kept across Gauss-Newton iterations, one BLAS thread."""

import pickle

import numpy as np
import pytest
import qdldl
from hypothesis import given, settings
from hypothesis import strategies as st
from threadpoolctl import threadpool_info

import factorgraph_ai as fgai
from factorgraph_ai.threads import small_products

from .graphs import random_affine_graph


def smoother(n: int, seed: int = 0, noise: str = "covariance"):
    """A constant-velocity smoother (the shape of `fgai bench scale`) and its data."""
    rng = np.random.default_rng(seed)
    f = np.array([[1, 0, 0.1, 0], [0, 1, 0, 0.1], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    q = 0.01 * np.eye(4) + 0.001
    g = fgai.FactorGraph("cv")
    x, y = g.latent("x", 4, count=n), g.observed("y", 2, count=n)
    g.gaussian(x[0], mean=np.zeros(4), covariance=np.eye(4), name="prior")
    g.gaussian(x[1:], mean=f @ x[:-1], covariance=q, name="dyn")
    if noise == "sigma":
        g.gaussian(y, mean=np.eye(2, 4) @ x, sigma=np.array([0.2, 0.3]), name="obs")
    else:
        g.gaussian(y, mean=np.eye(2, 4) @ x, covariance=np.array([[0.05, 0.01], [0.01, 0.08]]), name="obs")
    return g, {"y": rng.normal(size=(n, 2))}


def pendulum(n: int, jacobian: bool = True):
    g = fgai.FactorGraph("pendulum")
    x, y = g.latent("x", 2, count=n), g.observed("y", 1, count=n)
    g.gaussian(x[0], mean=np.array([0.3, 0.0]), variance=0.1, name="prior")
    g.gaussian(x[1:], mean=np.array([[1.0, 0.05], [-0.49, 1.0]]) @ x[:-1], variance=1e-3, name="dyn")
    jac = (lambda v: np.stack([np.cos(v[..., :1]), 0.0 * v[..., :1]], axis=-1)) if jacobian else None
    g.gaussian(y, mean=fgai.Nonlinear(lambda v: np.sin(v[..., :1]), inputs=[x], jacobian=jac), variance=0.01)
    angle = 0.3 * np.cos(0.157 * np.arange(n))
    return g, {"y": np.sin(angle)[:, None] + 0.05}


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 5), st.booleans())
def test_dense_and_sparse_agree_on_random_affine_graphs(seed, n, orders):
    g, data, rng = random_affine_graph(seed, n, orders=orders)
    dense, sparse = g.compile(backend="dense"), g.compile(backend="sparse")
    beliefs = {k: rng.normal(size=v.shape) for k, v in dense.mode(data).items()}
    for a, b in zip(dense.mode(data).values(), sparse.mode(data).values()):
        assert np.allclose(a, b, atol=1e-9 * (1 + np.max(np.abs(a))))
    for a, b in zip(dense.covariance(data).values(), sparse.covariance(data).values()):
        assert np.allclose(a, b, atol=1e-9)
    assert np.isclose(dense.value(beliefs, data), sparse.value(beliefs, data), rtol=1e-10)
    for name, grad in dense.gradient(beliefs, data).items():
        assert np.allclose(grad, sparse.gradient(beliefs, data)[name], atol=1e-8)


@pytest.mark.parametrize("n", [3, 40])
def test_both_backends_match_gtsam_on_the_smoother(n):
    g, data = smoother(n)
    for backend in ("dense", "sparse"):
        check = fgai.gtsam_check(g.compile(backend=backend), data)
        assert check.max_mode_difference < 1e-8 and check.max_covariance_difference < 1e-9, str(check)


def test_the_precomposed_maps_are_the_gradient_of_F():
    g, data = smoother(4)
    fe = g.compile(backend="dense")
    assert isinstance(fe.maps, fgai.AffineMaps)
    rng = np.random.default_rng(1)
    beliefs = {"x": rng.normal(size=(4, 4))}
    z, w = fe.pack_beliefs(beliefs)[0], fe.pack_data(data)[0]
    maps = fe.maps.gradient_maps()
    assert np.allclose(z @ maps.zz.T + w @ maps.zw.T + maps.z0, fe.gradient(beliefs, data)["x"])
    wz, ww, wc = fe.maps.whitened_maps(None)
    rw = z @ wz + w @ ww + wc
    assert np.isclose(0.5 * rw @ rw + fe.log_norm, fe.value(beliefs, data))
    assert fe.maps.term_rows("obs") == slice(4 + 12, 4 + 12 + 8)


def test_only_dense_affine_graphs_have_the_maps():
    g, _ = smoother(4)
    with pytest.raises(fgai.BackendError, match="sparse backend"):
        _ = g.compile(backend="sparse").maps
    with pytest.raises(fgai.DataError, match="nonlinear means"):
        _ = pendulum(4)[0].compile(backend="dense").maps


def test_auto_picks_dense_for_small_graphs_and_sparse_above_the_limit():
    limit = fgai.FreeEnergy.DENSE_LIMIT
    assert smoother(limit // 4)[0].compile().backend == "dense"
    assert smoother(limit // 4 + 1)[0].compile().backend == "sparse"
    assert pendulum(fgai.FreeEnergy.NONLINEAR_DENSE_LIMIT // 2 + 1)[0].compile().backend == "sparse"


def test_gauss_newton_orders_the_hessian_once(monkeypatch):
    class CountedSolver(qdldl.Solver):
        """qdldl's LDL': a new Solver is an AMD ordering and a symbolic analysis; update() is not."""

        made = updates = 0

        def __init__(self, *args, **kwargs):
            CountedSolver.made += 1
            super().__init__(*args, **kwargs)

        def update(self, *args, **kwargs):
            CountedSolver.updates += 1
            return super().update(*args, **kwargs)

    monkeypatch.setattr(qdldl, "Solver", CountedSolver)
    g, data = pendulum(60)
    fe = g.compile(backend="sparse")
    mode = fe.mode(data)["x"]
    assert CountedSolver.updates >= 2  # several Gauss-Newton iterations ...
    assert CountedSolver.made == 1  # ... on one ordering and symbolic analysis
    dense = g.compile(backend="dense").mode(data)["x"]
    assert np.allclose(mode, dense, atol=1e-8)


def test_small_products_run_on_one_blas_thread():
    with small_products():
        assert all(lib["num_threads"] == 1 for lib in threadpool_info() if lib["user_api"] == "blas")


def test_nonlinear_backends_agree_with_each_other_and_gtsam():
    g, data = pendulum(12)
    dense, sparse = g.compile(backend="dense"), g.compile(backend="sparse")
    assert np.allclose(dense.mode(data)["x"], sparse.mode(data)["x"], atol=1e-8)
    assert np.allclose(dense.covariance(data)["x"], sparse.covariance(data)["x"], atol=1e-9)
    check = fgai.gtsam_check(sparse, data)
    assert check.max_mode_difference < 1e-6, str(check)


@pytest.mark.parametrize("backend", ["dense", "sparse"])
def test_a_compiled_graph_pickles_with_its_maps_and_gives_the_same_answers(backend):
    # a controller copied or sent to a worker carries its compiled graph (tests/hostile/test_copies.py)
    graph = fgai.FactorGraph("affine")
    x, y = graph.latent("x", 3), graph.observed("y", 3)
    graph.gaussian(x, mean=np.zeros(3), variance=2.0, name="prior")
    graph.gaussian(y, mean=2.0 * x, variance=0.5, name="sensor")
    values = {"y": np.arange(3.0)}
    fe = graph.compile(backend=backend)
    copy = pickle.loads(pickle.dumps(fe))
    assert np.array_equal(copy.mode(values)["x"], fe.mode(values)["x"])
    assert np.array_equal(copy.covariance(values)["x"], fe.covariance(values)["x"])
