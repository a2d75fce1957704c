"""The sparse backend's linear algebra: whitened residual maps, H = J'PJ, mode, marginals.

Nothing here grows with the square of the graph: the maps are scipy.sparse CSR matrices,
H is factored once (see _determinacy.factorise) and reused for every mode call and every
batch column, and marginal blocks come from selected inversion on the factor's pattern.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ._errors import CovarianceTooLargeError


def apply(matrix: sp.spmatrix, x: np.ndarray) -> np.ndarray:
    """matrix @ x over the last axis of x ([n] or [..., n]), batch axes kept."""
    if x.ndim == 1:
        return matrix @ x
    flat = x.reshape(-1, x.shape[-1])
    return np.asarray(matrix @ flat.T).T.reshape(x.shape[:-1] + (matrix.shape[0],))


def block_pattern(layout) -> sp.coo_matrix:
    """Explicit zeros on every latent member's own [size, size] block of H.

    Selected inversion returns H^{-1} on the factor's pattern only; with these entries on
    it, each member's whole marginal block is there even where H's block is diagonal. The
    blocks are gathered by size, one set of index arrays per size: a graph declared node by
    node has thousands of single latents, and per-node index arrays were most of the cost."""
    singles, families = layout.single_latents()
    starts: dict[int, list] = {size: [firsts] for size, (_, firsts) in singles.items()}
    for node in families:  # block size -> first entries of its blocks, singles' first
        start = layout.z_slices.start(node.name)
        starts.setdefault(node.size, []).append(start + node.size * np.arange(node.count))
    rows, cols = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    for size, firsts in starts.items():  # the pattern's entries are zeros: their order is free
        idx = np.concatenate(firsts)[:, None] + np.arange(size)
        rows.append(np.repeat(idx, size, axis=1).ravel())  # idx[:, :, None] broadcast over columns
        cols.append(np.tile(idx, (1, size)).ravel())
    r, c = np.concatenate(rows), np.concatenate(cols)
    return sp.coo_matrix((np.zeros(r.size), (r, c)), shape=(layout.nz, layout.nz))


def gauss_newton_hessian(jac_w: sp.csr_matrix, layout, extra: sp.coo_matrix | None = None) -> sp.csc_matrix:
    """J_w' J_w (whitened Jacobian) with every member's block on the pattern, as CSC; ``extra``
    adds more explicit zeros (a fixed pattern across Gauss-Newton iterations)."""
    product = (jac_w.T @ jac_w).tocoo()
    pieces = [product, block_pattern(layout)] + ([extra] if extra is not None else [])
    rows = np.concatenate([p.row for p in pieces])
    cols = np.concatenate([p.col for p in pieces])
    vals = np.concatenate([p.data for p in pieces])
    return sp.csc_matrix((vals, (rows, cols)), shape=product.shape)  # duplicates summed, zeros kept


def member_blocks(layout, node) -> tuple[np.ndarray, np.ndarray, tuple]:
    """Row and column indices of every member's [size, size] block of the packed covariance."""
    members = node.count if node.is_family else 1
    start = layout.z_slices.start(node.name)
    idx = start + np.arange(members * node.size).reshape(members, node.size)
    rows = np.broadcast_to(idx[:, :, None], (members, node.size, node.size))
    cols = np.broadcast_to(idx[:, None, :], (members, node.size, node.size))
    shape = (members, node.size, node.size) if node.is_family else (node.size, node.size)
    return rows.ravel(), cols.ravel(), shape


def marginals(factorisation, layout) -> dict:
    """Each latent's marginal covariance: [size, size], or [count, size, size] for a family.

    Single latents of one size are looked up together (one call for a graph declared node by
    node, not one per node); each entry is the same lookup, so the same numbers."""
    out: dict = dict.fromkeys(layout.latent_names)  # in the latents' order
    singles, families = layout.single_latents()
    for node in families:
        rows, cols, shape = member_blocks(layout, node)
        out[node.name] = factorisation.inverse_entries(rows, cols).reshape(shape)
    for size, (names, firsts) in singles.items():
        idx = firsts[:, None] + np.arange(size)
        rows, cols = np.repeat(idx, size, axis=1).ravel(), np.tile(idx, (1, size)).ravel()
        blocks = factorisation.inverse_entries(rows, cols).reshape(len(names), size, size).copy()
        out.update(zip(names, blocks))  # views of this one private copy
    return out


def joint_block(factorisation, entries: np.ndarray) -> np.ndarray:
    """H^{-1}[entries][:, entries] by solving for those columns (multiple right-hand sides)."""
    if entries.size == 0:
        return np.zeros((0, 0))
    unit = np.zeros((factorisation.hessian.shape[0], entries.size))
    unit[entries, np.arange(entries.size)] = 1.0
    block = factorisation.solve(unit)[entries]
    return 0.5 * (block + block.T)


def check_full_size(graph_name: str, n: int, limit_bytes: float) -> None:
    need = 8.0 * n * n
    if need > limit_bytes:
        raise CovarianceTooLargeError(
            f"the full covariance of graph '{graph_name}' is {n} x {n} entries, {byte_size(need)} of "
            f"float64, above the limit of {byte_size(limit_bytes)} (FreeEnergy.FULL_COVARIANCE_LIMIT). "
            "Ask for each latent's marginal with fe.covariance(data), or for a few latents jointly "
            "with fe.joint_covariance(names, data)"
        )


def byte_size(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB"):
        if n < 1024 or unit == "TB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} TB"


#: data larger than this are solved scaled (see scaled_linear_solve)
SCALE_ABOVE = 1e100


def scaled_linear_solve(solve, w: np.ndarray, const: np.ndarray) -> np.ndarray:
    """``solve(w, const)`` of a map linear in (w, const), the affine mode on either backend.

    Data near the float64 limit are solved scaled down by the largest entry of w and const
    and scaled back, so the intermediate products do not overflow where the mode itself is
    finite: one rule for the dense and the sparse backend (a mode that is itself beyond
    float64 overflows on both, and FreeEnergy.mode names it)."""
    scale = max(float(np.max(np.abs(w), initial=0.0)), float(np.max(np.abs(const), initial=0.0)))
    if scale > SCALE_ABOVE:
        with np.errstate(over="ignore", invalid="ignore"):
            return scale * solve(w / scale, const / scale)
    return solve(w, const)


class SparseAffine:
    """F(z, w) = 1/2 |Aw z + Bw w + cw|^2 + log_norm with whitened sparse maps."""

    def __init__(self, assembly, layout):
        whiten = assembly.W
        self.Aw = (whiten @ assembly.A).tocsr()
        self.Bw = (whiten @ assembly.B).tocsr()
        self.cw = whiten @ assembly.c
        self.AwT, self.BwT = self.Aw.T.tocsr(), self.Bw.T.tocsr()
        self.log_norm = assembly.log_norm
        self.hessian = gauss_newton_hessian(self.Aw, layout)

    def whitened(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        return apply(self.Aw, z) + apply(self.Bw, w) + self.cw

    def value(self, z, w):
        rw = self.whitened(z, w)
        return 0.5 * np.sum(rw * rw, axis=-1) + self.log_norm

    def gradient(self, z, w) -> tuple[np.ndarray, np.ndarray]:
        rw = self.whitened(z, w)
        return apply(self.AwT, rw), apply(self.BwT, rw)

    def mode(self, factorisation, w: np.ndarray) -> np.ndarray:
        """Solve H z = -Aw'(Bw w + cw): one factorisation, each batch row a right-hand side.

        The mode is linear in (w, cw): data near the float64 limit are solved scaled down by
        their largest entry and scaled back, so the intermediate products do not overflow
        where the mode itself is finite (the same rule as the dense backend's, see
        scaled_linear_solve)."""
        return scaled_linear_solve(lambda ws, cs: self._solve_mode(factorisation, ws, cs), w, self.cw)

    def _solve_mode(self, factorisation, w: np.ndarray, cw: np.ndarray) -> np.ndarray:
        rhs = -apply(self.AwT, apply(self.Bw, w) + cw)
        if rhs.ndim == 1:
            return factorisation.solve(rhs)
        flat = rhs.reshape(-1, rhs.shape[-1])
        return factorisation.solve(flat.T).T.reshape(rhs.shape)
