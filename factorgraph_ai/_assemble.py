"""Every factor's residual stacked into sparse matrices: r = A z + B w + c (+ nonlinear parts).

Built factor by factor with vectorised numpy: a family factor of N members is one set of
coordinate arrays, not N Python objects. Rows follow the factors in declaration order,
members one after another, so factor ``f`` owns one contiguous row range. The noise is
kept as per-member blocks: the whitening W (block diagonal, W'W = Pi per member) turns
the residual into rw = W r and the free energy into 1/2 |rw|^2 + 1/2 sum ln|Sigma|.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import reduce
from itertools import accumulate, count
from operator import add, attrgetter
from typing import Any

import numpy as np
import scipy.sparse as sp

from ._family import FamilyExpr
from ._node import Node, identity
from ._noise import FamilyNoise, member_precisions, member_whitening
from ._ranges import Ranges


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
    rows: Mapping  # factor name -> slice of its rows (all members), see _ranges.Ranges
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


class WhitenedGram:
    """H = A'PA, A'PB and A'Pc of an affine graph, formed straight from each factor's
    coefficients whitened as they are placed (W'W = P per member): for every pair of a factor's
    terms, (W C_i)'(W C_j) is a [k_i, k_j] block scattered onto H, one product for all members
    when they share the coefficient and the noise. The m x nz product (WA)'(WA) of the
    assembled rows is never formed: it costs m nz (nz + nw) flops for a block-sparse result
    (docs/performance.md). See DenseBackend.WHITENED_GRAM_ABOVE."""

    def __init__(self, nz: int, nw: int):
        self.nz, self.nw = nz, nw
        self.acc = _Dense()
        self.whitening: np.ndarray = np.zeros((0, 0))
        self.terms: list = []  # the current factor's (columns [M, 1, k], W C [M, d, k], latent)

    def start(self, noise, members: int) -> None:
        """The next factor's whitening: W [d, d] shared, or [members, d, d] per member."""
        self._flush()
        shared = not isinstance(noise, FamilyNoise)
        self.whitening = noise.whitening if shared else member_whitening(noise, members)

    def term(self, rows, cols, vals, latent: bool) -> None:
        self.terms.append((cols if latent else cols + self.nz, self.whitening @ vals, latent))

    def const(self, rows, const: np.ndarray) -> None:
        """The factor's constant [members, dim], whitened: the last column of [A'PB | A'Pc]."""
        column = np.full((1, 1, 1), self.nz + self.nw)
        self.terms.append((column, self.whitening @ const[:, :, None], False))

    def _flush(self) -> None:
        for cols_i, white_i, latent in self.terms:
            if not latent:
                continue
            left, rows = np.swapaxes(white_i, 1, 2), np.swapaxes(cols_i, 1, 2)  # [M, k_i, d], [M, k_i, 1]
            for cols_j, white_j, _ in self.terms:
                self.acc.add(rows, cols_j, left @ white_j)
        self.terms = []

    def maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A'PA [nz, nz], A'PB [nz, nw], A'Pc [nz])."""
        self._flush()
        nz, nw = self.nz, self.nw
        out = self.acc.matrix((nz, nz + nw + 1))
        return out[:, :nz], out[:, nz : nz + nw], out[:, nz + nw]


def place_affine(
    expr, members: int, layout, row0: int, coo_z: _Coo, coo_w: _Coo, white: WhitenedGram | None = None
) -> np.ndarray:
    """Add ``expr``'s coefficients at rows row0 + t*dim + i (and, whitened, to ``white``);
    returns its constant [members*dim]."""
    dim = expr.dim
    rows = row0 + np.arange(members * dim).reshape(members, dim, 1)
    for slot, index, coef in terms_of(expr):
        cols = layout.slot_columns(slot, index)[:, None, :]  # [members or 1, 1, k]
        vals = coef if coef.ndim == 3 else coef[None]  # [members or 1, dim, k]
        latent = layout.is_latent_slot(slot)
        (coo_z if latent else coo_w).add(rows, cols, vals)
        if white is not None:
            white.term(rows, cols, vals, latent)
    const = expand(expr.const, (members, dim), np.float64)
    if white is not None:
        white.const(rows, const.reshape(members, dim))
    return const


def assemble(graph, layout, dense: bool = False, white: WhitenedGram | None = None) -> Assembly:
    """Stack every factor of ``graph`` (see the module docstring).

    ``dense=True`` gives dense arrays A, B, the placements and input maps (small graphs), and
    no whitening W (the dense backend keeps the precision P instead); ``white`` also gathers
    A'PA, A'PB and A'Pc (affine graphs). Single-node factors of one shape are placed as one
    stacked block (see rows_and_groups)."""
    acc = _Dense if dense else _Coo
    coo_a, coo_b, coo_w = acc(), acc(), acc()
    factors, nonlinear = graph.factors, []
    # every factor's rows first: groups interleave
    rows, starts, m, log_norm, groups = rows_and_groups(factors, layout.z_slices.names)
    c = np.empty(m)
    for group, pair in zip(groups.members, groups.shared):
        factor, members = factors[group[0]], len(group) if len(group) > 1 else factors[group[0]].members
        if white is not None:
            white.start(factor.noise, members)
        if len(group) > 1:
            block, const = _place_group(factors, group, pair, starts[group], layout, coo_a, coo_b, white)
        else:
            row0 = int(starts[group[0]])
            block = row0 + np.arange(members * factor.dim).reshape(members, factor.dim)
            const = place_affine(factor.residual, members, layout, row0, coo_a, coo_b, white)
            for coef, part in factor.residual.nonlinear:
                nonlinear.append(_nonlinear(factor, coef, part, layout, row0, acc))
        c[block.reshape(-1)] = const.reshape(-1)
        if not dense:
            coo_w.add(block[:, :, None], block[:, None, :], member_whitening(factor.noise, members))
    for term in nonlinear:  # placed before the total row count was known
        if dense:
            term.place = np.vstack([term.place, np.zeros((m - term.place.shape[0], term.place.shape[1]))])
        else:
            term.place.resize((m, term.place.shape[1]))
    return Assembly(
        coo_a.matrix((m, layout.nz)),
        coo_b.matrix((m, layout.nw)),
        c,
        None if dense else coo_w.matrix((m, m)),
        rows,
        log_norm,
        nonlinear,
    )


class Groups:
    """The factors' positions in groups (see rows_and_groups), and for each group whose members
    are all ``node ~ N(M @ other)`` with one shared M, that M."""

    def __init__(self):
        self.members: list[list[int]] = []
        self.shared: list = []  # per group: the M all its members share, or None
        self._position: dict = {}  # group key -> its position

    def add(self, i: int, key, coef):
        """Factor ``i`` into the group of ``key``; ``coef`` is its M (``node ~ N(M @ other)``)
        or None. Returns the append by which further factors of the same noise, M and node
        kinds join this group directly."""
        position = self._position.get(key)
        if position is None:
            position = self._position[key] = len(self.members)
            self.members.append([])
            self.shared.append(coef)
        elif coef is None or coef is not self.shared[position]:
            self.shared[position] = None  # mixed: placed from each residual (_stacked_terms)
        append = self.members[position].append
        append(i)
        return append

    def alone(self, i: int) -> None:
        """Factor ``i`` as a group of its own."""
        self.members.append([i])
        self.shared.append(None)


def rows_and_groups(factors, latent: dict) -> tuple[Ranges, np.ndarray, int, float, Groups]:
    """(the factors' row Ranges, the first row of each factor, the row count, 1/2 sum
    ln|Sigma| summed in declaration order, and the factors' Groups): a graph declared node by
    node has 10^4 factors, and each method or property call per factor cost more than the
    rest of the loop body, so rows are zipped in C and one loop forms the groups.

    Groups, in the order each first appears: affine single-node factors with the same noise
    object and the same term shapes (a graph declared node by node shares one Noise between
    its steps) form one group, placed as one stacked block like a family's members; every
    other factor is a group of its own. ``latent`` holds the latents' names
    (Layout.z_slices.names). Each (row, column) entry still gets its contributions in the same
    order, so A, B, c and W are the same numbers, bit for bit."""
    index = dict(zip(map(_NAME, factors), range(len(factors))))
    bounds, logdet = _bounds_and_logdet(factors)
    groups, joins = Groups(), dict[tuple, Any]()  # (noise, M, node kinds) -> Groups.add's append
    parts = zip(count(), *(map(get, factors) for get in (_TARGET, _MEAN, _COEF, _NOISE)))
    for i, target, other, coef, noise in parts:
        if type(other) is str and type(target) is Node and other != target.name:
            name = target.name  # node ~ N(M @ other), as Factor.node_pair() reads it
            short = (id(noise), id(coef), name in latent, other in latent)
            append = joins.get(short)
            if append is None:
                joins[short] = groups.add(i, _pair_key(target.dim, noise, coef, short), coef)
            else:
                append(i)
        else:
            _group_other(groups, i, factors[i], latent)
    return Ranges(index, bounds), np.array(bounds[:-1], dtype=np.int64), bounds[-1], 0.5 * logdet, groups


def _bounds_and_logdet(factors) -> tuple[list, float]:
    """Each factor's first row and the row count ([len + 1]), and sum ln|Sigma| in declaration
    order (reduce adds left to right, as a loop's += does)."""
    if list(map(_COUNT, factors)).count(None) == len(factors):  # single factors: zipped in C
        bounds = list(accumulate(map(_TARGET_DIM, factors), initial=0))
        return bounds, reduce(add, map(_LOGDET, factors), 0.0)
    bounds, logdet = [0], 0.0
    for factor in factors:
        bounds.append(bounds[-1] + factor.size)
        logdet += factor.logdet_covariance
    return bounds, logdet


_NAME, _TARGET, _MEAN, _COEF, _NOISE, _COUNT = (
    attrgetter(a) for a in ("name", "target", "_mean", "_coef", "noise", "count")
)
_TARGET_DIM, _TARGET_NAME = attrgetter("target.dim"), attrgetter("target.name")
_LOGDET = attrgetter("noise.logdet_covariance")


def _pair_key(dim: int, noise, coef, short: tuple) -> tuple:
    """The group key of ``node ~ N(M @ other)``: that of its residual's terms I and -M."""
    return (dim, id(noise), ((short[2], (dim, dim)), (short[3], coef.shape)))


def _group_other(groups: Groups, i: int, factor, latent: dict) -> None:
    """rows_and_groups for every factor but the ``node ~ N(M @ other)`` of gaussian()'s hot path."""
    pair = factor.node_pair()
    if pair is not None:  # node ~ N(other): the key without forming target - mean
        target, other, coef = pair
        short = (id(factor.noise), id(coef), target.name in latent, other.name in latent)
        groups.add(i, _pair_key(target.dim, factor.noise, coef, short), coef)
    elif factor.count is not None or not factor.is_affine or isinstance(factor.target, FamilyExpr):
        groups.alone(i)
    else:
        items = factor.residual.terms.items()
        key = (factor.dim, id(factor.noise), tuple((slot[0] in latent, c.shape) for slot, c in items))
        groups.add(i, key, None)


def _place_group(
    factors, group, pair, first_rows, layout, coo_z: _Coo, coo_w: _Coo, white: WhitenedGram | None
):
    """Place the same-shaped single-node factors at positions ``group`` (their first rows [K];
    ``pair`` the M they share, as in Groups.shared) as one block of K members: returns their
    rows [K, dim] and constants [K, dim]."""
    first = factors[group[0]]
    block = first_rows[:, None] + np.arange(first.dim)  # [K, dim]
    row3 = block[:, :, None]
    if pair is None:
        placed = _stacked_terms(list(map(factors.__getitem__, group)), layout)
    else:
        placed = _node_pair_terms(list(map(factors.__getitem__, group)), pair, layout)
    for latent, starts, coef in placed[0]:
        cols = starts[:, None, None] + np.arange(coef.shape[-1])  # [K, 1, k]
        (coo_z if latent else coo_w).add(row3, cols, coef)
        if white is not None:
            white.term(row3, cols, coef, latent)
    const = placed[1]
    if white is not None:
        white.const(row3, const)
    return block, const


def _stacked_terms(group, layout) -> tuple[list, np.ndarray]:
    """(latent, column starts [K], coefficients [K, dim, k]) of each term position, and the
    constants [K, dim], from each factor's residual."""
    terms = [list(f.residual.terms.items()) for f in group]
    placed = []
    for position, (slot, _) in enumerate(terms[0]):
        starts = np.array([layout.slot_start(items[position][0]) for items in terms])
        vals = np.stack([items[position][1] for items in terms])  # [K, dim, k]
        placed.append((layout.is_latent_slot(slot), starts, vals))
    const = np.empty((len(group), group[0].dim))
    for t, factor in enumerate(group):
        const[t] = factor.residual.const
    return placed, const


def _node_pair_terms(group: list, coef: np.ndarray, layout):
    """_stacked_terms of a group of ``node ~ N(M @ other)`` sharing one M (the graph's memo gives
    every ``F @ x`` with the same numbers the same matrix), from the nodes' names (read in C):
    the terms I and -M broadcast as [1, dim, k], the same numbers as each residual's, with no
    residual formed."""
    targets, others = list(map(_TARGET_NAME, group)), list(map(_MEAN, group))
    if set(map(type, others)) != {str}:  # some ``node ~ N(other)``: their mean is the node
        others = [other if type(other) is str else other.name for other in others]
    dim = group[0].dim
    placed = [
        (targets[0] in layout.z_slices.names, layout.starts(targets), identity(dim)[None]),
        (others[0] in layout.z_slices.names, layout.starts(others), (-coef)[None]),
    ]
    return placed, np.zeros((len(targets), dim))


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
