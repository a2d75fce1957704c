"""A few tiny solves at import, so a process's first real solve does not pay first calls.

numpy's linear-algebra and reduction functions cost 0.1 to 0.2 ms each on their first call
in a process (np.allclose 0.2 ms, cholesky 0.2 ms, eigh 0.2 ms, against 0.01 to 0.03 ms
after), and a small graph's declare + compile + mode + marginals makes a dozen such
calls: cold, that doubled a 5-step smoother's cost (issue 19; docs/performance.md).

One round is not enough: CPython (3.11+) specialises a function's bytecode only after it
has run several times, so a function run once at import still runs unspecialised in the
user's first call. Measured in fresh processes (best of 8, load about 4), the first
declare + compile + mode + marginals of the `fgai bench scale` smoother after import:
N = 5 1.03 ms after one round of the 2-step graph, 0.77 ms after ``ROUNDS`` = 4 rounds
(no gain from 6 or 10); N = 30 2.09 ms and 1.67 ms, and 1.96 ms with 4 rounds of the
2-step graph alone, so each round also solves a graph above
DenseBackend.WHITENED_GRAM_ABOVE rows (the dense backend's whitened-Gram path). The
sparse path runs in the first ``SPARSE_ROUNDS`` rounds only: more rounds of it gained
nothing at N = 100 (its first calls are in scipy.sparse and qdldl). The rounds add about
8 ms to an import of about a second (the package's own import time, best of 7: 7.0 ->
15.4 ms).
"""

from __future__ import annotations

import numpy as np

from ._graph import FactorGraph

#: rounds of the dense path at import, and of them the rounds that also run the sparse path
ROUNDS = 4
SPARSE_ROUNDS = 1


def warm_up(rounds: int = ROUNDS, sparse_rounds: int = SPARSE_ROUNDS) -> None:
    for k in range(rounds):
        backends = ("dense", "sparse") if k < sparse_rounds else ("dense",)
        for steps in (2, 24):  # 6 and 72 residual rows: both sides of WHITENED_GRAM_ABOVE
            _solve_once(steps, backends)


def _smoother(steps: int) -> FactorGraph:
    """A 2-D chain of ``steps`` steps, 1-D observations: 3 * steps residual rows."""
    g = FactorGraph("warm-up")
    x, y = g.latent("x", 2, count=steps), g.observed("y", 1, count=steps)
    g.gaussian(x[0], mean=np.zeros(2), covariance=np.array([[1.0, 0.1], [0.1, 1.0]]), name="prior")
    g.gaussian(x[1:], mean=np.eye(2) @ x[:-1], variance=np.ones(2), name="dyn")
    g.gaussian(y, mean=np.ones((1, 2)) @ x, sigma=1.0, name="obs")
    return g


def _solve_once(steps: int, backends) -> None:
    data = {"y": np.zeros((steps, 1))}
    for backend in backends:
        fe = _smoother(steps).compile(backend=backend)
        fe.mode(data)
        fe.covariance(data)
