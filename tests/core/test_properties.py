"""Property-based cross-checks on random affine graphs: our mode and covariance against
GTSAM, our gradient against finite differences, descend against mode."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai

from .graphs import random_affine_graph

graphs = st.tuples(st.integers(0, 2**31 - 1), st.integers(1, 5), st.booleans())


@settings(max_examples=40, deadline=None)
@given(graphs)
def test_mode_and_covariance_match_gtsam(case):
    seed, n, orders = case
    g, data, _ = random_affine_graph(seed, n, orders=orders)
    check = fgai.gtsam_check(g, data)
    scale = 1.0 + max(np.max(np.abs(v)) for v in check.ours_mode.values())
    assert check.max_mode_difference <= 1e-8 * scale, str(check)
    assert check.max_covariance_difference <= 1e-8, str(check)


@settings(max_examples=40, deadline=None)
@given(graphs)
def test_gradient_matches_finite_differences(case):
    seed, n, orders = case
    g, data, rng = random_affine_graph(seed, n, orders=orders)
    fe = g.compile()
    beliefs = {node.name: rng.normal(size=node.size) for node in g.latents}
    grad = fe.gradient(beliefs, data, wrt=[*fe.layout.latent_names, "y0", "g0"])
    for name, values in [*beliefs.items(), *data.items()]:
        for i in range(values.shape[0]):
            h = 1e-6
            plus = {k: v.copy() for k, v in beliefs.items()}, {k: v.copy() for k, v in data.items()}
            minus = {k: v.copy() for k, v in beliefs.items()}, {k: v.copy() for k, v in data.items()}
            where = 0 if name in beliefs else 1
            plus[where][name][i] += h
            minus[where][name][i] -= h
            fd = (fe.value(*plus) - fe.value(*minus)) / (2 * h)
            assert abs(fd - grad[name][i]) <= 1e-5 * (1 + abs(fd)), (name, i, fd, grad[name][i])


@settings(max_examples=25, deadline=None)
@given(st.tuples(st.integers(0, 2**31 - 1), st.integers(1, 5)))
def test_descend_with_small_rate_converges_to_mode(case):
    seed, n = case
    g, data, rng = random_affine_graph(seed, n)
    fe = g.compile()
    eig = np.linalg.eigvalsh(fe.hessian())
    rate, dt = 1.0 / eig[-1], 1.0  # dt * rate * curvature <= 1: monotone, stable
    steps = int(min(200_000, np.ceil(40 * eig[-1] / eig[0])))
    start = {node.name: rng.normal(size=node.size) for node in g.latents}
    out = fe.descend(start, data, rate=rate, dt=dt, steps=steps)
    mode = fe.mode(data)
    for name in mode:
        assert np.allclose(out[name], mode[name], atol=1e-6, rtol=1e-6)


def test_descend_rate_per_latent_dict_and_vector():
    g = fgai.FactorGraph("two")
    a, b = g.latent("a", 2), g.latent("b", 1)
    y = g.observed("y", 3)
    g.gaussian(y, mean=fgai.stack([a, b]), variance=1.0, name="p(y|a,b)")
    fe = g.compile()
    data = {"y": [1.0, 2.0, 3.0]}
    out = fe.descend({"a": [0, 0], "b": [0]}, data, rate={"a": [1.0, 0.0], "b": 2.0}, dt=0.1, steps=1)
    assert np.allclose(out["a"], [0.1, 0.0]) and np.allclose(out["b"], [0.6])
