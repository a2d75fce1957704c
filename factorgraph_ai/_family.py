"""Families: N nodes of one kind declared at once, and affine expressions over them.

``X = g.latent("x", 4, count=N)`` declares members ``x[0] ... x[N-1]``. ``X[t]`` is one
member, ``X[a:b]`` a sub-family, and a family expression pairs members by position:
``X[1:] - F @ X[:-1]`` has N-1 members, the t-th being ``x[t+1] - F x[t]``. A single node
(or a constant) broadcasts across a family. One ``gaussian()`` over a family expression
declares one factor per member, stored as one Factor with ``count`` members, so a graph
of 10^5 steps is a handful of Python objects and compiles with vectorised numpy.

A term is ``coef @ node_slot[index]``: ``index`` picks one member per family member
(``None`` for a single node, the same for every member), ``coef`` is ``[dim, k]``
(shared) or ``[count, dim, k]`` (per member).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ._errors import DimensionError, ForeignNodeError, ModelError
from ._expr import Expr, _fmt_index, _fmt_mat, as_expr, order_label
from .values import finite_array

Slot = tuple[str, int]


@dataclass(frozen=True)
class FamilyTerm:
    slot: Slot
    index: np.ndarray | None  # [count] member of the slot's family, or None for a single node
    coef: np.ndarray  # [dim, k] or [count, dim, k]


@dataclass(frozen=True)
class FamilyNonlinearPart:
    """One vectorised call ``fn(*inputs)`` on [count, d_k] arrays (or [B, count, d_k])."""

    fn: Callable
    inputs: tuple  # of affine FamilyExpr, all of the part's count
    jacobian: Callable | None
    dim: int
    label: str
    count: int


class FamilyExpr:
    """An affine expression over families: ``count`` members, each of dimension ``dim``."""

    __array_ufunc__ = None  # numpy must hand ``matrix @ family`` to __rmatmul__
    is_family = True

    def __init__(self, graph, count: int, dim: int, terms, const, nonlinear=(), label: str = ""):
        self.graph = graph
        self.count = int(count)
        self.dim = int(dim)
        self.terms: tuple[FamilyTerm, ...] = tuple(terms)
        const = np.asarray(const, dtype=float)
        if const.shape != (self.count, self.dim):  # broadcast_to costs microseconds; skip it when shaped
            const = np.broadcast_to(const, (self.count, self.dim))
        self.const = const
        self.nonlinear = tuple(nonlinear)  # (coef [dim, out] or [count, dim, out], part)
        self.label = label

    # -- combining with single nodes and constants ---------------------------------------------
    def _coerce(self, other, op: str) -> FamilyExpr:
        if isinstance(other, FamilyExpr):
            if other.count != self.count:
                raise DimensionError(
                    f"cannot {op} '{self.label}' ({self.count} members) and '{other.label}' "
                    f"({other.count} members); families pair by position, so slice both to the "
                    "same length, e.g. x[1:] with x[:-1]"
                )
            if other.dim != self.dim:
                raise DimensionError(
                    f"cannot {op} '{self.label}' (dim {self.dim}) and '{other.label}' (dim {other.dim}); "
                    "multiply by a matrix so the dimensions match"
                )
            return other
        if isinstance(other, Expr):
            return broadcast(other, self.count, self.dim, op, self.label)
        value = finite_array(other, f"the constant to {op} with '{self.label}'")
        if value.shape in ((), (self.dim,), (self.count, self.dim)):
            value = np.broadcast_to(value, (self.count, self.dim))
            return FamilyExpr(None, self.count, self.dim, (), value, (), _const_label(value))
        raise DimensionError(
            f"cannot {op} '{self.label}' ({self.count} members of dim {self.dim}) and a constant of "
            f"shape {value.shape}; use a scalar, [{self.dim}] or [{self.count}, {self.dim}]"
        )

    def _graph_with(self, other: FamilyExpr):
        if self.graph is not None and other.graph is not None and self.graph is not other.graph:
            raise ForeignNodeError(
                f"'{self.label}' and '{other.label}' belong to different graphs "
                f"('{self.graph.name}' and '{other.graph.name}'); declare every node in one graph"
            )
        return self.graph if self.graph is not None else other.graph

    def __add__(self, other):
        other = self._coerce(other, "add")
        label = self.label if other.label == "0" else f"{self.label} + {other.label}"
        return FamilyExpr(
            self._graph_with(other),
            self.count,
            self.dim,
            self.terms + other.terms,
            self.const + other.const,
            self.nonlinear + other.nonlinear,
            label,
        )

    def __radd__(self, other):
        return self._coerce(other, "add") + self

    def __neg__(self):
        return self._linear_map(-np.eye(self.dim), f"-({self.label})")

    def __sub__(self, other):
        """self + (-other) without the product by -I: every factor's residual is one of these."""
        other = self._coerce(other, "subtract")
        return FamilyExpr(
            self._graph_with(other),
            self.count,
            self.dim,
            self.terms + tuple(FamilyTerm(t.slot, t.index, -t.coef) for t in other.terms),
            self.const - other.const,
            self.nonlinear + tuple((-c, part) for c, part in other.nonlinear),
            f"{self.label} - ({other.label})",
        )

    def __rsub__(self, other):
        return self._coerce(other, "subtract") - self

    def __mul__(self, other):
        if isinstance(other, (Expr, FamilyExpr)):
            raise ModelError(f"'{self.label}' * '{other.label}' is not affine; use fgai.Nonlinear")
        value = finite_array(other, f"the coefficient of '{self.label}'")
        if value.ndim == 0:
            return self._linear_map(float(value) * np.eye(self.dim), f"{float(value):g}*({self.label})")
        if value.shape == (self.dim,):
            return self._linear_map(np.diag(value), f"diag(..)*({self.label})")
        raise DimensionError(
            f"cannot multiply '{self.label}' (dim {self.dim}) by an array of shape {value.shape}; "
            f"use a scalar, a vector of length {self.dim}, or a matrix with '@'"
        )

    __rmul__ = __mul__

    def __rmatmul__(self, matrix):
        matrix = finite_array(matrix, f"the matrix multiplying '{self.label}'")
        if matrix.ndim == 1:
            matrix = matrix[None, :]
        if matrix.ndim == 3 and matrix.shape[0] != self.count:
            raise DimensionError(
                f"per-member matrices of shape {matrix.shape} cannot multiply '{self.label}' "
                f"({self.count} members); give [{self.count}, out, {self.dim}]"
            )
        if matrix.ndim not in (2, 3) or matrix.shape[-1] != self.dim:
            raise DimensionError(
                f"matrix of shape {matrix.shape} cannot multiply '{self.label}' (dim {self.dim}); "
                f"it needs {self.dim} columns"
            )
        return self._linear_map(matrix, f"{_fmt_mat(matrix[0] if matrix.ndim == 3 else matrix)}@{self.label}")

    def __matmul__(self, other):
        raise ModelError(f"write matrix @ '{self.label}', not '{self.label}' @ matrix")

    def _linear_map(self, matrix: np.ndarray, label: str) -> FamilyExpr:
        """matrix @ every member: [out, dim] shared, or [count, out, dim] per member."""
        terms = [FamilyTerm(t.slot, t.index, matrix @ t.coef) for t in self.terms]
        const = np.einsum("...ij,...j->...i", matrix, self.const)
        nonlinear = [(matrix @ c, part) for c, part in self.nonlinear]
        out = matrix.shape[-2]
        return FamilyExpr(self.graph, self.count, out, terms, const, nonlinear, label)

    # -- members -----------------------------------------------------------------------------------
    def __getitem__(self, index) -> FamilyExpr:
        """``X[t]`` one member, ``X[a:b]`` (or an index array) a sub-family, paired by position."""
        picks = self._member_picks(index)
        terms = [
            FamilyTerm(t.slot, None if t.index is None else t.index[picks], _pick(t.coef, picks))
            for t in self.terms
        ]
        nonlinear = [(_pick(c, picks), _select_part(part, picks)) for c, part in self.nonlinear]
        return FamilyExpr(
            self.graph, len(picks), self.dim, terms, self.const[picks], nonlinear, self._member_label(index)
        )

    def _member_picks(self, index) -> np.ndarray:
        if isinstance(index, (int, np.integer)):
            if not -self.count <= index < self.count:
                raise DimensionError(
                    f"'{self.label}' has {self.count} members (0 to {self.count - 1}); "
                    f"there is no member {index}"
                )
            return np.array([index % self.count])
        if isinstance(index, slice) or (isinstance(index, np.ndarray) and index.dtype.kind in "iu"):
            picks = np.arange(self.count)[index]
            if picks.size == 0:
                raise DimensionError(f"'{self.label}'[{_fmt_index(index)}] selects no member")
            return picks
        raise ModelError(
            f"index '{self.label}' with an integer, a slice or an integer array, not {type(index).__name__}; "
            "to pick components, multiply by a selector matrix (np.eye(dim)[rows] @ family)"
        )

    def _member_label(self, index) -> str:
        if isinstance(index, (int, np.integer)):
            return f"{self.label}[{int(index) % self.count}]"
        return f"{self.label}[{_fmt_index(index) if isinstance(index, slice) else '...'}]"

    def __len__(self):
        return self.count

    def __bool__(self):
        return True

    def __repr__(self):
        return f"<FamilyExpr {self.label} ({self.count} members of dim {self.dim})>"

    def __str__(self):
        return self.label

    @property
    def is_affine(self) -> bool:
        return not self.nonlinear

    def slots(self) -> set:
        found = {t.slot for t in self.terms}
        for _, part in self.nonlinear:
            for inp in part.inputs:
                found |= inp.slots()
        return found

    def _wrapped_label(self) -> str:
        return f"({self.label})" if " " in self.label else self.label


class Family(FamilyExpr):
    """A declared family of ``count`` nodes (latent, observed or given), members ``name[t]``."""

    def __init__(self, graph, name: str, kind: str, dim: int, count: int, orders: int = 1):
        self.name = name
        self.kind = kind
        self.orders = orders
        term = FamilyTerm((name, 0), np.arange(count), np.eye(dim))
        super().__init__(graph, count, dim, (term,), np.zeros(dim), (), name)

    def d(self, k: int) -> FamilyExpr:
        """The k-th generalised order of every member."""
        if not isinstance(k, (int, np.integer)) or not 0 <= k < self.orders:
            raise DimensionError(
                f"family '{self.name}' has orders 0 to {self.orders - 1}; there is no order {k!r}"
            )
        term = FamilyTerm((self.name, int(k)), np.arange(self.count), np.eye(self.dim))
        return FamilyExpr(self.graph, self.count, self.dim, (term,), 0.0, (), order_label(self.name, k))

    @property
    def size(self) -> int:
        """Entries of one member in a packed vector: dim times orders."""
        return self.dim * self.orders

    def member_name(self, t: int) -> str:
        return f"{self.name}[{t}]"

    def __repr__(self):
        extra = f", orders={self.orders}" if self.orders > 1 else ""
        return f"<{self.kind} family '{self.name}' count={self.count} dim={self.dim}{extra}>"


def broadcast(
    expr: Expr, count: int, dim: int | None = None, op: str = "combine", other: str = ""
) -> FamilyExpr:
    """A single-node expression repeated for every member of a family of ``count``."""
    if dim is not None and expr.dim != dim:
        raise DimensionError(
            f"cannot {op} '{other}' (dim {dim}) and '{expr.label}' (dim {expr.dim}); "
            "multiply by a matrix so the dimensions match"
        )
    if expr.nonlinear:
        raise ModelError(
            f"'{expr.label}' is a nonlinear mean of single nodes; to use it across a family, "
            "declare the Nonlinear on family inputs so it is called once per family"
        )
    terms = [FamilyTerm(slot, None, coef) for slot, coef in expr.terms.items()]
    return FamilyExpr(expr.graph, count, expr.dim, terms, expr.const, (), expr.label)


def family_nonlinear(fn, inputs: Sequence, jacobian, name, dim) -> FamilyExpr:
    """A Nonlinear whose inputs include a family: ``fn`` runs once on [count, d_k] arrays."""
    count = next(i.count for i in inputs if isinstance(i, FamilyExpr))
    fam = []
    for inp in inputs:
        if not isinstance(inp, FamilyExpr):
            inp = broadcast(as_expr(inp, what="Nonlinear input"), count)
        if inp.count != count:
            raise DimensionError(
                f"Nonlinear inputs have {count} and {inp.count} members ('{inp.label}'); "
                "slice the families to the same length"
            )
        if not inp.is_affine:
            raise ModelError(f"Nonlinear input '{inp.label}' is itself nonlinear; fold it into one function")
        fam.append(inp)
    fname = name or getattr(fn, "__name__", "f")
    fname = "f" if fname == "<lambda>" else fname
    label = f"{fname}({', '.join(i.label for i in fam)})"
    if dim is None:
        try:
            out = np.asarray(fn(*[np.zeros((count, i.dim)) for i in fam]), dtype=float)
        except Exception as exc:  # the user's function; report it in their terms
            raise ModelError(f"calling {label} on zeros [{count}, dim] failed ({exc}); pass dim=") from exc
        dim = int(out.shape[-1])
    part = FamilyNonlinearPart(fn, tuple(fam), jacobian, int(dim), label, count)
    graph = next((i.graph for i in fam if i.graph is not None), None)
    return FamilyExpr(graph, count, dim, (), 0.0, ((np.eye(dim), part),), label)


def as_family(value, count: int, dim: int, what: str) -> FamilyExpr:
    """Node, expression, family expression or constant, as a family of ``count`` members."""
    if isinstance(value, FamilyExpr):
        return value
    if isinstance(value, Expr):
        return broadcast(value, count, dim, "pair", what)
    arr = finite_array(value, what)
    if arr.shape in ((), (dim,), (count, dim)):
        arr = np.broadcast_to(arr, (count, dim))
        return FamilyExpr(None, count, dim, (), arr, (), _const_label(arr))
    raise DimensionError(f"{what} must be a scalar, [{dim}] or [{count}, {dim}], not shape {arr.shape}")


def _pick(coef: np.ndarray, picks: np.ndarray) -> np.ndarray:
    return coef[picks] if coef.ndim == 3 else coef


def _select_part(part: FamilyNonlinearPart, picks: np.ndarray) -> FamilyNonlinearPart:
    inputs = tuple(inp[picks] for inp in part.inputs)
    return FamilyNonlinearPart(part.fn, inputs, part.jacobian, part.dim, part.label, len(picks))


def _const_label(value: np.ndarray) -> str:
    flat = np.ravel(value)
    if flat.size and np.all(flat == flat[0]):
        return f"{float(flat[0]):g}"
    return "c"
