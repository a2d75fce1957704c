"""One tiny solve at import, so a process's first real solve does not pay numpy's first calls.

numpy's linear-algebra and reduction functions cost 0.1 to 0.2 ms each on their first call
in a process (np.allclose 0.2 ms, cholesky 0.2 ms, eigh 0.2 ms, against 0.01 to 0.03 ms
after), and a small graph's declare + compile + mode + marginals makes a dozen such
calls: cold, that doubled a 5-step smoother's cost (issue 19; docs/performance.md). A
two-step smoother is declared, compiled on both backends and solved here instead, once,
while the toolkit is imported (about 3 ms beside an import of about a second).
"""

from __future__ import annotations

import numpy as np

from ._graph import FactorGraph


def warm_up(rounds: int = 1) -> None:
    for _ in range(rounds):
        _solve_once()


def _solve_once() -> None:
    g = FactorGraph("warm-up")
    x, y = g.latent("x", 2, count=2), g.observed("y", 1, count=2)
    g.gaussian(x[0], mean=np.zeros(2), covariance=np.array([[1.0, 0.1], [0.1, 1.0]]), name="prior")
    g.gaussian(x[1:], mean=np.eye(2) @ x[:-1], variance=np.ones(2), name="dyn")
    g.gaussian(y, mean=np.ones((1, 2)) @ x, sigma=1.0, name="obs")
    data = {"y": np.zeros((2, 1))}
    for backend in ("dense", "sparse"):
        fe = g.compile(backend=backend)
        fe.mode(data)
        fe.covariance(data)
