"""Families and the sparse backend: against GTSAM, against the dense backend, against a
Kalman + RTS smoother written here, and on GTSAM's own linear test problems."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai

from .graphs import random_spd

DT = 0.1
F_CV = np.array([[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0], [0, 0, 0, 1.0]])
C_CV = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
Q_CV = 0.1 * np.array(
    [[DT**3 / 3, 0, DT**2 / 2, 0], [0, DT**3 / 3, 0, DT**2 / 2], [DT**2 / 2, 0, DT, 0], [0, DT**2 / 2, 0, DT]]
)
R_CV = np.array([[0.05, 0.01], [0.01, 0.08]])


def smoother(n):
    g = fgai.FactorGraph("cv smoother")
    x, y = g.latent("x", 4, count=n), g.observed("y", 2, count=n)
    g.gaussian(x[0], mean=np.zeros(4), covariance=np.eye(4), name="prior")
    g.gaussian(x[1:], mean=F_CV @ x[:-1], covariance=Q_CV, name="dyn")
    g.gaussian(y, mean=C_CV @ x, covariance=R_CV, name="obs")
    return g


def kalman_rts(ys, m0, p0, f, q, c, r):
    """A Kalman filter and Rauch-Tung-Striebel smoother, written out independently."""
    n = ys.shape[0]
    mf, pf, mp, pp = [], [], [], []
    m, p = m0, p0
    for t in range(n):
        if t:
            m, p = f @ m, f @ p @ f.T + q
        mp.append(m)
        pp.append(p)
        gain = p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
        m, p = m + gain @ (ys[t] - c @ m), (np.eye(len(m)) - gain @ c) @ p
        mf.append(m)
        pf.append(p)
    ms, ps = [mf[-1]], [pf[-1]]
    for t in range(n - 2, -1, -1):
        gain = pf[t] @ f.T @ np.linalg.inv(pp[t + 1])
        ms.insert(0, mf[t] + gain @ (ms[0] - mp[t + 1]))
        ps.insert(0, pf[t] + gain @ (ps[0] - pp[t + 1]) @ gain.T)
    return np.array(ms), np.array(ps)


@pytest.mark.parametrize("backend", ["dense", "sparse"])
def test_smoother_equals_kalman_rts(backend):
    ys = np.random.default_rng(3).normal(size=(60, 2))
    fe = smoother(60).compile(backend)
    assert fe.backend == backend
    ms, ps = kalman_rts(ys, np.zeros(4), np.eye(4), F_CV, Q_CV, C_CV, R_CV)
    assert np.allclose(fe.mode({"y": ys})["x"], ms, atol=1e-9)
    assert np.allclose(fe.covariance({"y": ys})["x"], ps, atol=1e-10)


def test_sparse_backend_equals_dense_everywhere():
    rng = np.random.default_rng(4)
    g = smoother(25)
    dense, sparse = g.compile("dense"), g.compile("sparse")
    data = {"y": rng.normal(size=(3, 25, 2))}
    beliefs = {"x": rng.normal(size=(3, 25, 4))}
    assert np.allclose(dense.value(beliefs, data), sparse.value(beliefs, data), rtol=1e-12)
    gd, gs = dense.gradient(beliefs, data, wrt=["x", "y"]), sparse.gradient(beliefs, data, wrt=["x", "y"])
    for k in gd:
        assert np.allclose(gd[k], gs[k], rtol=1e-10, atol=1e-8)
    assert np.allclose(dense.mode(data)["x"], sparse.mode(data)["x"], atol=1e-10)
    step = dict(rate=1e-7, dt=1.0, steps=30)
    assert np.allclose(dense.descend(beliefs, data, **step)["x"], sparse.descend(beliefs, data, **step)["x"])
    names = ["x[2]", "x[7]"]
    assert np.allclose(dense.joint_covariance(names), sparse.joint_covariance(names), atol=1e-12)
    assert np.allclose(dense.covariance(joint=True), sparse.covariance(joint=True), atol=1e-12)


def random_mixed_graph(seed):
    """Families of random length and dimension, chained and cross-linked, with single nodes."""
    rng = np.random.default_rng(seed)
    g = fgai.FactorGraph(f"mixed-{seed}")
    n, d = int(rng.integers(2, 7)), int(rng.integers(1, 4))
    x = g.latent("x", d, count=n)
    s = g.latent("s", int(rng.integers(1, 3)))
    y = g.observed("y", d, count=n)
    goal = g.given("goal", s.dim)
    g.gaussian(s, mean=goal, covariance=random_spd(rng, s.dim), name="p(s)")
    g.gaussian(x[0], mean=rng.normal(size=d), variance=float(rng.uniform(0.5, 2)), name="p(x0)")
    per_member = np.stack([random_spd(rng, d) for _ in range(n - 1)])
    mix = rng.normal(size=(d, s.dim))
    g.gaussian(x[1:], mean=rng.normal(size=(d, d)) @ x[:-1] + mix @ s, covariance=per_member, name="dyn")
    variances = rng.uniform(0.3, 3.0, (n, d))  # per member, diagonal
    g.gaussian(y, mean=rng.normal(size=(d, d)) @ x, covariance=variances[:, :, None] * np.eye(d), name="obs")
    data = {"y": rng.normal(size=(n, d)), "goal": rng.normal(size=s.dim)}
    return g, data


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_mixed_graphs_match_gtsam_and_dense(seed):
    g, data = random_mixed_graph(seed)
    sparse, dense = g.compile("sparse"), g.compile("dense")
    check = fgai.gtsam_check(sparse, data)
    scale = 1.0 + max(np.max(np.abs(v)) for v in check.ours_mode.values())
    assert check.max_mode_difference <= 1e-8 * scale, str(check)
    assert check.max_covariance_difference <= 1e-8, str(check)
    for name, cov in dense.covariance(data).items():
        assert np.allclose(cov, sparse.covariance(data)[name], atol=1e-10)
        assert np.allclose(dense.mode(data)[name], sparse.mode(data)[name], atol=1e-9 * scale)


def test_gtsam_gaussian_factor_graph_test_problem():
    # GTSAM's python/gtsam/tests/test_GaussianFactorGraph.py: x1 - x0 = 1, x2 - x1 = 1, x0 = 0
    g = fgai.FactorGraph("gtsam GaussianFactorGraph test")
    x = g.latent("x", 2, count=3)
    g.gaussian(x[1:], mean=x[:-1] + np.ones(2), variance=1.0, name="odometry")
    g.gaussian(x[0], mean=np.zeros(2), variance=1.0, name="prior")
    mode = g.compile("sparse").mode({})["x"]
    assert np.allclose(mode, [[0, 0], [1, 1], [2, 2]], atol=1e-12)
    assert fgai.gtsam_check(g, {}).agrees(1e-10)


def test_gtsam_kalman_filter_linear_example():
    # GTSAM's KalmanFilter test: F = B = H = I, u = [1, 0], Q = R = 0.01 I, z_t = [t, 0]
    g = fgai.FactorGraph("gtsam KalmanFilter example")
    x = g.latent("x", 2, count=4)
    z = g.observed("z", 2, count=3)
    u = g.given("u", 2)
    g.gaussian(x[0], mean=np.zeros(2), variance=0.01, name="p(x0)")
    g.gaussian(x[1:], mean=x[:-1] + u, variance=0.01, name="motion")
    g.gaussian(z, mean=x[1:], variance=0.01, name="measurement")
    data = {"z": [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], "u": [1.0, 0.0]}
    fe = g.compile("sparse")
    assert np.allclose(fe.mode(data)["x"], [[0, 0], [1, 0], [2, 0], [3, 0]], atol=1e-12)
    _, ps = kalman_rts(
        np.array(data["z"]),
        np.array([1.0, 0.0]),
        0.02 * np.eye(2),
        np.eye(2),
        0.01 * np.eye(2),
        np.eye(2),
        0.01 * np.eye(2),
    )
    assert np.allclose(fe.covariance(data)["x"][-1], ps[-1], atol=1e-14)  # the filter's last P
    assert fgai.gtsam_check(g, data).agrees(1e-10)


def test_nonlinear_family_is_called_once_per_evaluation():
    calls = []

    def sin_of_angle(x):
        calls.append(x.shape)
        return np.sin(x[..., :1])

    def jac(x):
        return np.stack([np.cos(x[..., :1]), np.zeros_like(x[..., :1])], axis=-1)

    n = 40
    g = fgai.FactorGraph("pendulum")
    x, y = g.latent("x", 2, count=n), g.observed("y", 1, count=n)
    g.gaussian(x[0], mean=[0.3, 0.0], variance=0.1, name="prior")
    g.gaussian(x[1:], mean=np.array([[1, 0.05], [-0.49, 1]]) @ x[:-1], variance=[1e-4, 1e-3], name="dyn")
    g.gaussian(y, mean=fgai.Nonlinear(sin_of_angle, inputs=[x], jacobian=jac), variance=0.01, name="obs")
    data = {"y": np.sin(0.3 * np.cos(0.157 * np.arange(n)))[:, None]}
    calls.clear()
    sparse = g.compile("sparse")
    mode = sparse.mode(data)["x"]
    assert calls and all(shape == (n, 2) for shape in calls)
    assert np.allclose(mode, g.compile("dense").mode(data)["x"], atol=1e-9)
    check = fgai.gtsam_check(sparse, data)
    assert check.max_mode_difference < 1e-6 and check.max_covariance_difference < 1e-8, str(check)


def test_family_length_mismatch_names_both_sides():
    g = fgai.FactorGraph("bad")
    x = g.latent("x", 2, count=10)
    with pytest.raises(fgai.DimensionError, match=r"'x\[1:\]' has 9 members.*'x\[:-2\]' has 8"):
        g.gaussian(x[1:], mean=x[:-2], variance=1.0)
    with pytest.raises(fgai.DimensionError, match=r"'x\[1:\]' \(9 members\).*'x\[:-2\]' \(8 members\)"):
        x[1:] - x[:-2]


def test_wrong_data_count_names_the_family_and_shape():
    fe = smoother(10).compile()
    with pytest.raises(fgai.DataError, match=r"'y'.*family of 10 members.*\[10, 2\]"):
        fe.mode({"y": np.zeros((9, 2))})


def test_full_covariance_too_large_says_how_much():
    fe = smoother(2000).compile("sparse")
    fe.FULL_COVARIANCE_LIMIT = 1e6
    with pytest.raises(fgai.CovarianceTooLargeError, match=r"8000 x 8000 entries, 488 MB"):
        fe.covariance({"y": np.zeros((2000, 2))}, joint=True)


def test_determinacy_is_scale_aware_and_names_members():
    g = fgai.FactorGraph("scales")
    a, b = g.latent("a", 1), g.latent("b", 1)
    y = g.observed("y", 1)
    g.gaussian(a, mean=0.0, variance=1e6, name="weak prior")
    g.gaussian(y, mean=b, variance=1e-6, name="sharp sensor")
    for backend in ("dense", "sparse"):
        assert g.compile(backend).mode({"y": [1.0]})["b"] == pytest.approx(1.0)
    h = fgai.FactorGraph("loose chain")
    x = h.latent("x", 1, count=5)
    h.gaussian(x[1:], mean=x[:-1], variance=1.0, name="chain")  # only differences: one free direction
    with pytest.raises(fgai.IndeterminateError, match=r"'x\[0\]', 'x\[1\]'"):
        h.compile("sparse").mode({})


def test_dense_maps_of_a_sparse_graph_say_what_to_use():
    fe = smoother(5).compile("sparse")
    with pytest.raises(fgai.BackendError, match="sparse backend.*descend"):
        fe.descent_step(1.0, 1e-3)
    with pytest.raises(fgai.BackendError, match="choose one of auto, dense, sparse"):
        smoother(5).compile("fast")


def test_auto_backend_keeps_small_graphs_dense():
    assert smoother(10).compile().backend == "dense"
    assert smoother(1000).compile().backend == "sparse"
