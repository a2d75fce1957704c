"""Random affine factor graphs for the property-based tests."""

from __future__ import annotations

import numpy as np

import factorgraph_ai as fgai


def random_spd(rng, n, lo=0.5, hi=2.0):
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (q * rng.uniform(lo, hi, n)) @ q.T


def random_noise(rng, n):
    kind = rng.integers(3)
    if kind == 0:
        return {"variance": float(rng.uniform(0.3, 3.0))}
    if kind == 1:
        return {"precision": rng.uniform(0.3, 3.0, n)}
    return {"covariance": random_spd(rng, n)}


def random_affine_graph(seed: int, n_latents: int, max_dim: int = 7, orders: bool = False, n_extra: int = 3):
    """A determined random affine graph: a prior on every latent, plus random mixing factors
    (each over at most three latents, GTSAM's JacobianFactor limit) and random inputs."""
    rng = np.random.default_rng(seed)
    g = fgai.FactorGraph(f"random-{seed}")
    latents = [
        g.latent(f"z{i}", int(rng.integers(1, max_dim + 1)), orders=int(rng.integers(1, 3)) if orders else 1)
        for i in range(n_latents)
    ]
    inputs = [
        g.observed("y0", int(rng.integers(1, max_dim + 1))),
        g.given("g0", int(rng.integers(1, max_dim + 1))),
    ]
    for node in latents:
        for k in range(node.orders):
            src = inputs[int(rng.integers(2))]
            g.gaussian(
                node.d(k),
                mean=rng.normal(size=(node.dim, src.dim)) @ src + rng.normal(size=node.dim),
                name=f"prior_{node.name}_{k}",
                **random_noise(rng, node.dim),
            )
    for j in range(n_extra):
        picks = rng.choice(n_latents, size=min(n_latents, int(rng.integers(1, 4))), replace=False)
        dim = int(rng.integers(1, max_dim + 1))
        nodes = [latents[i] for i in picks]
        target = rng.normal(size=(dim, nodes[0].dim)) @ nodes[0]
        mean = fgai.constant(rng.normal(size=dim))
        for node in nodes[1:]:
            mean = mean + rng.normal(size=(dim, node.dim)) @ node.d(int(rng.integers(node.orders)))
        src = inputs[int(rng.integers(2))]
        mean = mean + rng.normal(size=(dim, src.dim)) @ src
        g.gaussian(target, mean=mean, name=f"mix{j}", **random_noise(rng, dim))
    data = {n.name: rng.normal(size=n.dim) for n in inputs}
    return g, data, rng
