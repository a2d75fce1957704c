"""Selected inversion in numpy: H^{-1} on the band of its LDL' factor, block by block.

qdldl's AMD ordering leaves a chain's factor L inside a narrow band (w = 10 rows below the
diagonal for the 4-D smoother). Cut the columns into blocks J of b >= w columns; the rows
of L[:, J] below J then lie in the next block R alone, and with M = L_RJ L_JJ^{-1}

    Z_RJ = -Z_RR M,        Z_JJ = L_JJ^{-T} D_J^{-1} L_JJ^{-1} + M' Z_RR M

(the block form of the Takahashi recurrences, from the last block to the first) gives every
entry of Z = (P'HP)^{-1} within the band. Each block is a handful of dense b x b products,
so the Python loop runs n / b times and the work is n b^2; only the band of Z is kept.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

MIN_BLOCK = 32  # columns per block at least: fewer Python iterations, still tiny products


def _band_template(block: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(r, c) of a [2b, b] block with 0 <= r - c <= width: the band entries it holds."""
    r, c = np.nonzero(np.subtract.outer(np.arange(2 * block), np.arange(block)) >= 0)
    keep = (r - c) <= width
    return r[keep], c[keep]


def band_of(lower, n_pad: int, width: int) -> np.ndarray:
    """L as [n_pad, width + 1]: band[j, k] = L[j + k, j] (k = 0 is the implied unit diagonal)."""
    lower = lower.tocsc()
    cols = np.repeat(np.arange(lower.shape[1]), np.diff(lower.indptr))
    band = np.zeros((n_pad + 1, width + 1))
    band[cols, lower.indices - cols] = lower.data
    band[:, 0] = 1.0
    return band


def band_width(lower) -> int:
    """Rows of L below the diagonal, at most, over its columns."""
    lower = lower.tocsc()
    cols = np.repeat(np.arange(lower.shape[1]), np.diff(lower.indptr))
    return int(np.max(lower.indices - cols)) if cols.size else 0


def banded_selected_inverse(lower, pivots: np.ndarray):
    """Z on the band of L; returns a lookup for Z entries (entries off the band raise)."""
    n = pivots.shape[0]
    width = band_width(lower)
    block = max(MIN_BLOCK, width)
    blocks = -(-n // block)
    n_pad = (blocks + 1) * block  # one block of decoupled padding after the last
    lband = band_of(lower, n_pad, width)
    d = np.ones(n_pad)
    d[:n] = pivots
    zband = _recurrences(lband, d, block, blocks, width)
    return lambda rows, cols: _lookup(zband, width, rows, cols)


def _recurrences(lband, d, block: int, blocks: int, width: int) -> np.ndarray:
    r, c = _band_template(block, width)
    zband = np.zeros((blocks * block, width + 1))
    z_next = np.diag(1.0 / d[blocks * block : (blocks + 1) * block])  # the padding block
    for b in range(blocks - 1, -1, -1):
        j0 = b * block
        dense = np.zeros((2 * block, block))
        dense[r, c] = lband[j0 + c, r - c]
        # unit lower triangular: LAPACK's triangular inverse, a tenth of np.linalg.inv's cost
        l_inv, _ = lapack.dtrtri(dense[:block], lower=1, unitdiag=1)
        m = dense[block:] @ l_inv
        z_rj = -z_next @ m
        z_jj = (l_inv.T / d[j0 : j0 + block]) @ l_inv - m.T @ z_rj
        z_jj = 0.5 * (z_jj + z_jj.T)
        zband[j0 + c, r - c] = np.concatenate([z_jj, z_rj])[r, c]
        z_next = z_jj
    return zband


def _lookup(zband, width: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    lo, hi = np.minimum(rows, cols), np.maximum(rows, cols)
    if np.any(hi - lo > width):
        raise ValueError("an entry off the factor's band was asked for")  # internal: never by users
    return zband[lo, hi - lo]
