"""Block-chain solves for windowed graphs: a forward (information filter) pass and a
backward (Rauch-Tung-Striebel) pass over blocks r_0 .. r_{n-1} of one size.

The energy of a window is a sum of quadratics in the absolute block values:

    1/2 r_0' L r_0 - r_0' e                                    (the window's prior)
  + sum_k  1/2 r_k' Hd_k r_k + r_k' gd_k                          (terms on block k)
  + sum_{k>=1} 1/2 r_{k-1}' Hu_k r_{k-1} + r_{k-1}' Ho_k r_k + r_{k-1}' gu_k
                                                               (terms linking k-1 and k)

The forward pass eliminates r_0, r_1, ... in turn: the filtered information
(Lf_k, ef_k) of block k holds every term on blocks <= k. The backward pass recovers the
window's means and marginal covariances from the newest block down. Each step is a few
nr x nr products, so a window of n blocks costs O(n nr^3), and the newest block alone
O(nr^3): what makes a fixed-lag update constant in time.

Every kernel has a numpy twin; numba compiles them unless FACTORGRAPH_AI_KERNEL=numpy.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import kernels


def _forward_step(lf, ef, hu, ho, hd, gu, gd, out_lf, out_ef, out_ainv, out_xh, out_xa):
    """Eliminate block k-1 from the filtered (lf, ef) and the link terms (hu, ho, gu) into
    block k's filtered information; keeps A^-1, A^-1 Ho and A^-1 a for the backward pass.
    Returns False when A is not positive definite (the window is undetermined)."""
    a_mat = lf + hu
    a_vec = ef - gu
    for i in range(a_mat.shape[0]):
        if not a_mat[i, i] > 0.0:
            return False
    ainv = np.linalg.inv(a_mat)
    ainv = 0.5 * (ainv + ainv.T)
    xh = ainv @ ho
    xa = ainv @ a_vec
    out_lf[:, :] = hd - ho.T @ xh
    out_ef[:] = -gd - ho.T @ xa
    out_ainv[:, :] = ainv
    out_xh[:, :] = xh
    out_xa[:] = xa
    return True


def _forward(lf0, ef0, hu, ho, hd, gu, gd, start, lf, ef, ainv, xh, xa):
    """The forward pass from block ``start`` (whose lf/ef are set) to the last block.
    Returns the first block whose elimination failed, or -1."""
    lf[start] = lf0
    ef[start] = ef0
    for k in range(start + 1, hd.shape[0]):
        ok = _forward_step(
            lf[k - 1], ef[k - 1], hu[k], ho[k], hd[k], gu[k], gd[k], lf[k], ef[k], ainv[k], xh[k], xa[k]
        )
        if not ok:
            return k - 1
    return -1


def _backward(lf, ef, ainv, xh, xa, stop, means, covs):
    """Smoothed means and marginal covariances of blocks n-1 down to ``stop``."""
    n = lf.shape[0]
    last = np.linalg.inv(lf[n - 1])
    covs[n - 1] = 0.5 * (last + last.T)
    means[n - 1] = covs[n - 1] @ ef[n - 1]
    for k in range(n - 1, stop, -1):
        means[k - 1] = xa[k] - xh[k] @ means[k]
        cov = ainv[k] + xh[k] @ covs[k] @ xh[k].T
        covs[k - 1] = 0.5 * (cov + cov.T)


def _affine_tick(mats, vecs, i, consts, gmap, g0, w, mean, cov):
    """Block i of an affine chain from the tick's inputs w: its terms (consts = [hu, ho, hd];
    linear terms [gu; gd] = gmap w + g0), its forward step from block i-1, and the newest
    block's mean and covariance. ``mats``/``vecs`` are ChainBuffers' stacked arrays.
    Returns False when the step failed."""
    nr = consts.shape[1]
    q = gmap @ w + g0
    hd, ho, hu, lf, ainv, xh = mats[0], mats[1], mats[2], mats[3], mats[4], mats[5]
    gd, gu, ef, xa = vecs[0], vecs[1], vecs[2], vecs[3]
    hu[i], ho[i], hd[i] = consts[0], consts[1], consts[2]
    gu[i], gd[i] = q[:nr], q[nr:]
    ok = _forward_step(
        lf[i - 1], ef[i - 1], hu[i], ho[i], hd[i], gu[i], gd[i], lf[i], ef[i], ainv[i], xh[i], xa[i]
    )
    newest = np.linalg.inv(lf[i])
    cov[:, :] = 0.5 * (newest + newest.T)
    mean[:] = cov @ ef[i]
    return ok


def _compile() -> tuple[Callable, Callable, Callable, Callable]:
    jit = kernels.jit()  # None: FACTORGRAPH_AI_KERNEL=numpy, or no numba
    if jit is None:
        return _forward_step, _forward, _backward, _affine_tick
    step = jit(_forward_step)
    globals()["_forward_step"] = step  # the other kernels call the compiled step
    return step, jit(_forward), jit(_backward), jit(_affine_tick)


FORWARD_STEP, FORWARD, BACKWARD, AFFINE_TICK = _compile()

_NAMES = ("hd", "ho", "hu", "gd", "gu", "lf", "ef", "ainv", "xh", "xa")


class ChainBuffers:
    """The terms and the forward pass of a window of up to ``capacity`` blocks of size ``nr``.

    The window is blocks ``start .. start + n - 1`` of arrays twice that long: dropping the
    oldest block moves ``start`` on, and the window is copied back to the front only when it
    reaches the end, so sliding costs O(1) per tick (amortised), not O(capacity)."""

    def __init__(self, capacity: int, nr: int):
        size = 2 * capacity
        self.mats, self.vecs = np.zeros((6, size, nr, nr)), np.zeros((4, size, nr))
        self.hd, self.ho, self.hu, self.lf, self.ainv, self.xh = self.mats
        self.gd, self.gu, self.ef, self.xa = self.vecs
        self.start = 0

    def room(self, n: int) -> None:
        """Make sure block n (one past the window of n blocks) fits, compacting if needed."""
        if self.start + n >= self.hd.shape[0]:
            for value in (self.mats, self.vecs):
                value[:, :n] = value[:, self.start : self.start + n].copy()
            self.start = 0

    def shift(self, n: int) -> None:
        """Drop the oldest of the window's ``n`` blocks: block k+1 becomes block k."""
        self.start += 1

    def view(self, name: str, n: int) -> np.ndarray:
        return getattr(self, name)[self.start : self.start + n]

    def forward(self, n: int, start: int = 0) -> int:
        """Forward pass over the window's ``n`` blocks from ``start`` (its lf/ef set); returns the
        first block whose elimination failed, or -1."""
        v = [self.view(name, n) for name in _NAMES]
        hd, ho, hu, gd, gu, lf, ef, ainv, xh, xa = v
        return int(
            FORWARD(lf[start].copy(), ef[start].copy(), hu, ho, hd, gu, gd, start, lf, ef, ainv, xh, xa)
        )

    def backward(self, n: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """Means [n, nr] and covariances [n, nr, nr] of blocks ``stop`` .. n-1 (others zero)."""
        nr = self.hd.shape[1]
        means, covs = np.zeros((n, nr)), np.zeros((n, nr, nr))
        v = {name: self.view(name, n) for name in ("lf", "ef", "ainv", "xh", "xa")}
        BACKWARD(v["lf"], v["ef"], v["ainv"], v["xh"], v["xa"], stop, means, covs)
        return means, covs
