"""An affine fixed-lag window held whole, for the ticks when it is not a chain.

A fragment that joins ticks more than one apart (a loop closure inside the window) makes
the window's information matrix more than block-tridiagonal, and marginalising the older
end of it fills in the blocks between the newer end and the rest. Until that coupling has
left the window the smoother keeps the information (Lambda [n nr, n nr], eta, energy
1/2 v' Lambda v - v' eta) as one dense matrix: a tick costs O((n nr)^2 nr) and a read a
dense solve, both bounded by the lag, not by t. Once the matrix is block-tridiagonal
again (the fill is exact zeros once both ends have left), it goes back into the chain.
"""

from __future__ import annotations

import numpy as np

from ._chain import ChainBuffers


class DenseWindow:
    """The window's whole information; blocks of ``nr`` entries, oldest first."""

    def __init__(self, bufs: ChainBuffers, n: int, nr: int):
        self.nr = nr
        v = {name: bufs.view(name, n) for name in ("hd", "ho", "hu", "gd", "gu", "lf", "ef")}
        self.lam, self.eta = np.zeros((n * nr, n * nr)), np.zeros(n * nr)
        self.lam[:nr, :nr], self.eta[:nr] = v["lf"][0], v["ef"][0]
        for k in range(1, n):
            self._link(k, v["hu"][k], v["ho"][k], v["hd"][k], v["gu"][k], v["gd"][k])

    @property
    def n(self) -> int:
        return len(self.eta) // self.nr

    def _block(self, i: int) -> slice:
        return slice(i * self.nr, (i + 1) * self.nr)

    def _link(self, k: int, hu, ho, hd, gu, gd) -> None:
        """Tick k's chain terms: on block k-1 (hu, gu), between k-1 and k (ho), on k (hd, gd)."""
        a, b = self._block(k - 1), self._block(k)
        self.lam[a, a] += hu
        self.lam[a, b] += ho
        self.lam[b, a] += ho.T
        self.lam[b, b] += hd
        self.eta[a] -= gu
        self.eta[b] -= gd

    def add_tick(self, hu, ho, hd, gu, gd) -> None:
        """A new newest block with its tick's terms."""
        n, nr = self.n, self.nr
        lam = np.zeros(((n + 1) * nr, (n + 1) * nr))
        lam[: n * nr, : n * nr] = self.lam
        self.lam, self.eta = lam, np.concatenate([self.eta, np.zeros(nr)])
        self._link(n, hu, ho, hd, gu, gd)

    def add(self, positions: list[int], h: np.ndarray, q: np.ndarray) -> None:
        """A quadratic 1/2 v' h v + v' q over the stacked blocks at ``positions``."""
        entries = np.concatenate([np.arange(p * self.nr, (p + 1) * self.nr) for p in positions])
        self.lam[np.ix_(entries, entries)] += h
        self.eta[entries] -= q

    def marginalise_oldest(self) -> None:
        """The Schur complement of block 0: rows that block 0 does not touch stay exact zeros."""
        nr = self.nr
        a, rest = slice(0, nr), slice(nr, None)
        coupling = self.lam[rest, a]
        x = np.linalg.solve(self.lam[a, a], np.column_stack([self.lam[a, rest], self.eta[a]]))
        lam = self.lam[rest, rest] - coupling @ x[:, :-1]
        self.lam = 0.5 * (lam + lam.T)
        self.eta = self.eta[rest] - coupling @ x[:, -1]

    def solve(self) -> tuple[np.ndarray, np.ndarray]:
        """Means [n, nr] and marginal covariances [n, nr, nr] of every block."""
        cov = np.linalg.inv(self.lam)
        cov = 0.5 * (cov + cov.T)
        means = (cov @ self.eta).reshape(self.n, self.nr)
        covs = np.stack([cov[self._block(k), self._block(k)] for k in range(self.n)])
        return means, covs

    def is_chain(self) -> bool:
        """Whether every block beyond the first off-diagonal is exactly zero."""
        nr, n = self.nr, self.n
        return all(not self.lam[: (k - 1) * nr, self._block(k)].any() for k in range(2, n))

    def to_chain(self, bufs: ChainBuffers) -> None:
        """Write the window back into chain buffers (all of a block's terms on its diagonal)."""
        n = self.n
        bufs.start = 0
        v = {name: bufs.view(name, n) for name in ("hd", "ho", "hu", "gd", "gu", "lf", "ef")}
        for name in ("ho", "hu", "gu"):
            v[name][:] = 0.0
        for k in range(n):
            v["hd"][k], v["gd"][k] = self.lam[self._block(k), self._block(k)], -self.eta[self._block(k)]
            if k:
                v["ho"][k] = self.lam[self._block(k - 1), self._block(k)]
        v["lf"][0], v["ef"][0] = v["hd"][0], -v["gd"][0]
        bufs.forward(n, 0)
