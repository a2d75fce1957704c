"""A leading batch axis gives the same numbers as a loop over rows."""

import numpy as np
import pytest

import factorgraph_ai as fgai

from .graphs import random_affine_graph


@pytest.mark.parametrize("seed", range(5))
def test_batched_equals_loop(seed):
    g, _, rng = random_affine_graph(seed, 3, orders=True)
    fe = g.compile()
    B = 6
    data = {n.name: rng.normal(size=(B, n.dim)) for n in g.inputs}
    beliefs = {n.name: rng.normal(size=(B, n.size)) for n in g.latents}
    value = fe.value(beliefs, data)
    grad = fe.gradient(beliefs, data, wrt=[*fe.layout.latent_names, "y0"])
    mode = fe.mode(data)
    desc = fe.descend(beliefs, data, rate=0.01, dt=1.0, steps=7)
    assert value.shape == (B,)
    for i in range(B):
        row_d = {k: v[i] for k, v in data.items()}
        row_b = {k: v[i] for k, v in beliefs.items()}
        assert np.isclose(value[i], fe.value(row_b, row_d))
        for k, v in fe.gradient(row_b, row_d, wrt=[*fe.layout.latent_names, "y0"]).items():
            assert np.allclose(grad[k][i], v)
        for k, v in fe.mode(row_d).items():
            assert np.allclose(mode[k][i], v)
        for k, v in fe.descend(row_b, row_d, rate=0.01, dt=1.0, steps=7).items():
            assert np.allclose(desc[k][i], v)


def test_batched_data_with_unbatched_beliefs_broadcasts():
    g, _, rng = random_affine_graph(3, 2)
    fe = g.compile()
    data = {n.name: rng.normal(size=(4, n.dim)) for n in g.inputs}
    beliefs = {n.name: rng.normal(size=n.size) for n in g.latents}
    assert fe.value(beliefs, data).shape == (4,)


def test_nonlinear_batched_mode_equals_loop():
    g = fgai.FactorGraph("pendulum-ish")
    th = g.latent("th", 2)
    y = g.observed("y", 2)
    g.gaussian(
        y,
        mean=fgai.Nonlinear(np.sin, inputs=[th], jacobian=lambda t: np.cos(t)[..., :, None] * np.eye(2)),
        variance=0.1,
        name="p(y|th)",
    )
    g.gaussian(th, mean=0.0, variance=1.0, name="p(th)")
    fe = g.compile()
    ys = np.array([[0.2, -0.4], [0.5, 0.1], [-0.3, 0.3]])
    batched = fe.mode({"y": ys})["th"]
    for i in range(3):
        assert np.allclose(batched[i], fe.mode({"y": ys[i]})["th"], atol=1e-10)
