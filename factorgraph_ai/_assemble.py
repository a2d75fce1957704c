"""Every factor's residual stacked into sparse matrices: r = A z + B w + c (+ nonlinear parts).

Built factor by factor with vectorised numpy: a family factor of N members is one set of
coordinate arrays, not N Python objects. Rows follow the factors in declaration order,
members one after another, so factor ``f`` owns one contiguous row range. The noise is
kept as per-member blocks: the whitening W (block diagonal, W'W = Pi per member) turns
the residual into rw = W r and the free energy into 1/2 |rw|^2 + 1/2 sum ln|Sigma|.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from ._family import FamilyExpr
from ._noise import FamilyNoise, member_precisions, member_whitening


@dataclass
class NonlinearTerm:
    """``place @ fn(inputs)`` added to r; inputs are affine maps of (z, w), one per function argument.

    Sparse (CSR) matrices, or dense arrays when the graph was assembled dense."""

    part: object  # NonlinearPart or FamilyNonlinearPart
    count: int | None  # members (None: a single-node part, fn takes [din])
    place: Any  # [m, members*out]
    inputs: list  # (Ez [members*din, nz], Ew [members*din, nw], e [members*din], din)
    factor: str


@dataclass
class Assembly:
    A: sp.csr_matrix  # [m, nz]
    B: sp.csr_matrix  # [m, nw]
    c: np.ndarray  # [m]
    W: sp.csr_matrix | None  # [m, m] block-diagonal whitening (None when assembled dense)
    rows: dict  # factor name -> slice of its rows (all members)
    log_norm: float
    nonlinear: list = field(default_factory=list)

    @property
    def m(self) -> int:
        return self.c.shape[0]


class _Coo:
    """Coordinate lists, appended factor by factor and summed once at the end."""

    def __init__(self):
        self.rows: list = []
        self.cols: list = []
        self.vals: list = []

    def add(self, rows, cols, vals):
        shape = np.broadcast(rows, cols, vals).shape
        self.rows.append(expand(rows, shape, np.int64))
        self.cols.append(expand(cols, shape, np.int64))
        self.vals.append(expand(vals, shape, np.float64))

    def matrix(self, shape) -> sp.csr_matrix:
        if not self.rows:
            return sp.csr_matrix(shape)
        r, c, v = (np.concatenate(a) for a in (self.rows, self.cols, self.vals))
        return sp.csr_matrix((v, (r, c)), shape=shape)


class _Dense(_Coo):
    """The same coordinate lists summed into a dense array: for small graphs, building
    scipy.sparse objects costs more than the whole dense compile (docs/performance.md)."""

    def matrix(self, shape) -> np.ndarray:  # type: ignore[override]
        if not self.rows:
            return np.zeros(shape)
        r, c, v = (np.concatenate(a) for a in (self.rows, self.cols, self.vals))
        flat = np.bincount(r * shape[1] + c, weights=v, minlength=shape[0] * shape[1])
        return flat.reshape(shape)


def expand(a, shape: tuple, dtype) -> np.ndarray:
    """``a`` broadcast to ``shape``, as a new flat array (an assignment: np.broadcast_to and
    np.broadcast_arrays cost several microseconds per call, most of a small graph's assembly)."""
    out = np.empty(shape, dtype=dtype)
    out[...] = a
    return out.reshape(-1)


def terms_of(expr) -> list:
    """(slot, index, coef) of an Expr (single nodes) or a FamilyExpr."""
    if isinstance(expr, FamilyExpr):
        return [(t.slot, t.index, t.coef) for t in expr.terms]
    return [(slot, None, coef) for slot, coef in expr.terms.items()]


def place_affine(expr, members: int, layout, row0: int, coo_z: _Coo, coo_w: _Coo) -> np.ndarray:
    """Add ``expr``'s coefficients at rows row0 + t*dim + i; returns its constant [members*dim]."""
    dim = expr.dim
    rows = row0 + np.arange(members * dim).reshape(members, dim, 1)
    for slot, index, coef in terms_of(expr):
        cols = layout.slot_columns(slot, index)[:, None, :]  # [members or 1, 1, k]
        vals = coef if coef.ndim == 3 else coef[None]  # [members or 1, dim, k]
        (coo_z if layout.is_latent_slot(slot) else coo_w).add(rows, cols, vals)
    return expand(expr.const, (members, dim), np.float64)


def assemble(graph, layout, dense: bool = False) -> Assembly:
    """Stack every factor of ``graph`` (see the module docstring).

    ``dense=True`` gives dense arrays A, B, the placements and input maps (small graphs), and
    no whitening W (the dense backend keeps the precision P instead)."""
    acc = _Dense if dense else _Coo
    coo_a, coo_b, coo_w = acc(), acc(), acc()
    consts, rows, nonlinear = [], {}, []
    m = 0
    for factor in graph.factors:
        members, dim = factor.members, factor.dim
        residual = factor.residual
        consts.append(place_affine(residual, members, layout, m, coo_a, coo_b))
        if not dense:
            block = m + np.arange(members * dim).reshape(members, dim)
            coo_w.add(block[:, :, None], block[:, None, :], member_whitening(factor.noise, members))
        for coef, part in residual.nonlinear:
            nonlinear.append(_nonlinear(factor, coef, part, layout, m, acc))
        rows[factor.name] = slice(m, m + members * dim)
        m += members * dim
    for term in nonlinear:  # placed before the total row count was known
        if dense:
            term.place = np.vstack([term.place, np.zeros((m - term.place.shape[0], term.place.shape[1]))])
        else:
            term.place.resize((m, term.place.shape[1]))
    return Assembly(
        coo_a.matrix((m, layout.nz)),
        coo_b.matrix((m, layout.nw)),
        np.concatenate(consts) if consts else np.zeros(0),
        None if dense else coo_w.matrix((m, m)),
        rows,
        0.5 * sum(f.logdet_covariance for f in graph.factors),
        nonlinear,
    )


def _nonlinear(factor, coef, part, layout, row0: int, acc=_Coo) -> NonlinearTerm:
    """The placement [m, members*out] of one nonlinear part and the affine maps of its inputs."""
    count = getattr(part, "count", None)
    members, dim, out = factor.members, factor.dim, part.dim
    rows = row0 + np.arange(members * dim).reshape(members, dim, 1)
    cols = (np.arange(members) * out)[:, None, None] + np.arange(out)[None, None, :]
    place = acc()
    place.add(rows, cols, coef if coef.ndim == 3 else coef[None])
    inputs = []
    for inp in part.inputs:
        coo_z, coo_w = acc(), acc()
        const = place_affine(inp, members, layout, 0, coo_z, coo_w)
        n_in = members * inp.dim
        inputs.append(
            (coo_z.matrix((n_in, layout.nz)), coo_w.matrix((n_in, layout.nw)), const.copy(), inp.dim)
        )
    return NonlinearTerm(
        part, count, place.matrix((row0 + members * dim, members * out)), inputs, factor.name
    )


def dense_precision(factors) -> np.ndarray:
    """The block-diagonal precision P [m, m] of ``factors`` (dense: small graphs only)."""
    blocks = [member_precisions(f.noise, f.members) for f in factors]
    m = sum(b.shape[0] * b.shape[1] for b in blocks)
    out = np.zeros((m, m))
    i = 0
    for group in blocks:
        members, d = group.shape[:2]
        idx = i + np.arange(members * d).reshape(members, d)
        out[idx[:, :, None], idx[:, None, :]] = group  # every member's block in one assignment
        i += members * d
    return out


def whitened_rows(factors, rows: dict, matrix: np.ndarray) -> np.ndarray:
    """W @ matrix for the block-diagonal whitening W (W'W = P per member), factor by factor:
    [m, k] rows of ``matrix`` ([m] for a vector), without forming the m x m precision. A
    noise shared by a family's members is one product over all of them, not one per member."""
    out = np.empty_like(matrix)
    k = 1 if matrix.ndim == 1 else matrix.shape[1]
    for f in factors:
        sl, members, d = rows[f.name], f.members, f.dim
        block = matrix[sl].reshape(members, d, k)
        if isinstance(f.noise, FamilyNoise):  # one W per member
            whitened = member_whitening(f.noise, members) @ block
        else:  # W @ block[t] for every t as one product: block rows as [members*k, d] @ W'
            flat = np.swapaxes(block, 1, 2).reshape(members * k, d) @ f.noise.whitening.T
            whitened = np.swapaxes(flat.reshape(members, k, d), 1, 2)
        out[sl] = whitened.reshape(out[sl].shape)
    return out
