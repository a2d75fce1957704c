"""Selected inversion: the entries of H^{-1} on the pattern of its LDL' factor (Takahashi).

With P'HP = (I + L) D (I + L)' (L strictly lower, from qdldl), Z = (P'HP)^{-1} satisfies,
column by column from the last,

    Z[i, j] = -sum_{k in S_j} Z[i, k] L[k, j]        for i in S_j (the pattern of L[:, j])
    Z[j, j] = 1 / D[j] - sum_{k in S_j} L[k, j] Z[k, j]

and every Z[i, k] the sums need lies on the pattern again (S_j is a clique of the filled
graph). The work is sum_j |S_j|^2, linear in the graph's size for chains and grids of
bounded width, and nothing of size n^2 is formed. The loops are compiled with numba:
they walk the factor's pattern entry by entry, which numpy cannot vectorise.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _find(lp, li, col, row):
    """Position of (row, col) in the CSC pattern (sorted rows), or -1."""
    lo, hi = lp[col], lp[col + 1] - 1
    while lo <= hi:
        mid = (lo + hi) // 2
        r = li[mid]
        if r == row:
            return mid
        if r < row:
            lo = mid + 1
        else:
            hi = mid - 1
    return -1


@njit(cache=True)
def _entry(lp, li, zx, zd, i, k):
    if i == k:
        return zd[i]
    if i < k:
        i, k = k, i
    pos = _find(lp, li, k, i)
    return zx[pos] if pos >= 0 else 0.0


@njit(cache=True)
def takahashi(lp, li, lx, d):
    """Z on the pattern of L: (off-diagonal values aligned with li, diagonal [n])."""
    n = d.shape[0]
    zx = np.zeros(lx.shape[0])
    zd = np.zeros(n)
    for j in range(n - 1, -1, -1):
        start, end = lp[j], lp[j + 1]
        for a in range(start, end):
            i = li[a]
            s = 0.0
            for b in range(start, end):
                s += _entry(lp, li, zx, zd, i, li[b]) * lx[b]
            zx[a] = -s
        diag = 1.0 / d[j]
        for a in range(start, end):
            diag -= lx[a] * zx[a]
        zd[j] = diag
    return zx, zd


@njit(cache=True)
def gather(lp, li, zx, zd, rows, cols):
    """Z[rows[t], cols[t]] for every t (entries off the pattern are not needed here)."""
    out = np.empty(rows.shape[0])
    for t in range(rows.shape[0]):
        out[t] = _entry(lp, li, zx, zd, rows[t], cols[t])
    return out


def selected_inverse(lower, pivots: np.ndarray):
    """Run the recurrences on qdldl's ``L`` (CSC) and ``D``; returns a lookup for Z entries."""
    lower = lower.tocsc()
    lower.sort_indices()
    lp, li = lower.indptr.astype(np.int64), lower.indices.astype(np.int64)
    zx, zd = takahashi(lp, li, lower.data.astype(float), pivots.astype(float))
    return lambda rows, cols: gather(lp, li, zx, zd, rows.astype(np.int64), cols.astype(np.int64))
