"""Affine expressions of graph nodes, and nonlinear means.

An expression is ``sum_k M_k @ node_k + c``: a dict from node slot to coefficient matrix
and a constant vector, plus (rarely) nonlinear parts ``C @ fn(inputs)``. Keeping the
coefficients explicit is what lets ``compile()`` stack every factor into fixed matrices.
A slot is ``(node name, order)``; inputs only have order 0.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from numbers import Number

import numpy as np

from ._errors import DataError, DimensionError, ForeignNodeError, ModelError
from .values import finite_array

Slot = tuple[str, int]


def order_label(name: str, order: int) -> str:
    """Paper notation for a generalised order: mu, mu', mu'', mu^(3)."""
    if order <= 3:
        return name + "'" * order
    return f"{name}^({order})"


@dataclass(frozen=True)
class NonlinearPart:
    """One call of a user's function inside an expression."""

    fn: Callable
    inputs: tuple  # of Expr, all affine
    jacobian: Callable | None
    dim: int
    label: str


class Expr:
    """An affine expression of nodes; build it with +, -, *, / by scalars, ``@`` and slicing."""

    # numpy must hand ``matrix @ expr`` and ``vector * expr`` to our reflected operators
    __array_ufunc__ = None
    is_family = False

    def __init__(self, graph, dim: int, terms: dict, const, nonlinear=(), label: str = "", atomic=True):
        self.graph = graph
        self.dim = int(dim)
        self.terms = terms
        self.const = np.asarray(const, dtype=float).reshape(self.dim)
        self.nonlinear = tuple(nonlinear)
        self.label = label
        self._atomic = atomic  # False when the label is a sum and needs brackets when scaled

    # -- construction helpers -------------------------------------------------------
    def _wrapped_label(self) -> str:
        return self.label if self._atomic else f"({self.label})"

    def _coerce(self, other, op: str) -> Expr:
        if isinstance(other, Expr):
            if other.dim != self.dim:
                raise DimensionError(
                    f"cannot {op} '{self.label}' (dim {self.dim}) and '{other.label}' (dim {other.dim}); "
                    "slice, stack or multiply by a matrix so the dimensions match"
                )
            return other
        value = finite_array(other, f"the constant to {op} with '{self.label}'")
        if value.ndim == 0:
            value = np.full(self.dim, float(value))
        if value.ndim != 1 or value.shape[0] != self.dim:
            raise DimensionError(
                f"cannot {op} '{self.label}' (dim {self.dim}) and a constant of shape {np.shape(other)}; "
                f"use a scalar or a vector of length {self.dim}"
            )
        return constant(value)

    @staticmethod
    def _merge_graph(*exprs: Expr):
        """The one graph the expressions' nodes belong to (None for constants only)."""
        owner = None
        for e in exprs:
            if e.graph is None:
                continue
            if owner is not None and e.graph is not owner.graph:
                raise ForeignNodeError(
                    f"'{owner.label}' and '{e.label}' belong to different graphs "
                    f"('{owner.graph.name}' and '{e.graph.name}'); declare every node of a factor in "
                    "one graph"
                )
            owner = owner or e
        return None if owner is None else owner.graph

    def _linear_map(self, matrix: np.ndarray, label: str, atomic=True) -> Expr:
        """matrix @ self, applied to every coefficient."""
        terms = {slot: matrix @ coef for slot, coef in self.terms.items()}
        nonlinear = tuple((matrix @ c, part) for c, part in self.nonlinear)
        return Expr(self.graph, matrix.shape[0], terms, matrix @ self.const, nonlinear, label, atomic)

    # -- arithmetic -------------------------------------------------------------------
    def __add__(self, other):
        if getattr(other, "is_family", False):
            return NotImplemented  # the family broadcasts this expression (FamilyExpr.__radd__)
        other = self._coerce(other, "add")
        graph = self._merge_graph(self, other)
        terms = dict(self.terms)
        for slot, coef in other.terms.items():
            terms[slot] = terms[slot] + coef if slot in terms else coef
        label = f"{self.label} + {other.label}" if other.label != "0" else self.label
        return Expr(
            graph, self.dim, terms, self.const + other.const, self.nonlinear + other.nonlinear, label, False
        )

    def __radd__(self, other):
        if getattr(other, "is_family", False):
            return NotImplemented
        return self._coerce(other, "add") + self

    def __neg__(self):
        return self._linear_map(-np.eye(self.dim), f"-{self._wrapped_label()}", False)

    def __sub__(self, other):
        if getattr(other, "is_family", False):
            return NotImplemented
        other = self._coerce(other, "subtract")
        negated = Expr(  # -other, without the product by -I (every factor's residual is one)
            other.graph,
            other.dim,
            {slot: -coef for slot, coef in other.terms.items()},
            -other.const,
            tuple((-c, part) for c, part in other.nonlinear),
            "",
            False,
        )
        result = self + negated
        result.label = f"{self.label} - {other._wrapped_label()}"
        return result

    def __rsub__(self, other):
        if getattr(other, "is_family", False):
            return NotImplemented
        return self._coerce(other, "subtract") - self

    def __mul__(self, other):
        if isinstance(other, Expr):
            raise ModelError(
                f"'{self.label}' * '{other.label}' is not affine; use fgai.Nonlinear for products of nodes"
            )
        value = finite_array(other, f"the coefficient of '{self.label}'")
        if value.ndim == 0:
            return self._linear_map(
                float(value) * np.eye(self.dim), f"{_fmt(float(value))}*{self._wrapped_label()}"
            )
        if value.ndim == 1 and value.shape[0] == self.dim:
            text = _fmt(float(value[0])) if np.all(value == value[0]) else f"diag({_fmt_vec(value)})"
            return self._linear_map(np.diag(value), f"{text}*{self._wrapped_label()}")
        raise DimensionError(
            f"cannot multiply '{self.label}' (dim {self.dim}) by an array of shape {value.shape}; "
            f"use a scalar, a vector of length {self.dim}, or a matrix with '@'"
        )

    __rmul__ = __mul__

    def __truediv__(self, other):
        value = finite_array(other, f"the divisor of '{self.label}'")
        if np.any(value == 0.0):
            raise DataError(f"division of '{self.label}' by zero; every divisor must be non-zero")
        return self * (1.0 / value)

    def __rmatmul__(self, matrix):
        matrix = finite_array(matrix, f"the matrix multiplying '{self.label}'")
        if matrix.ndim == 1:
            matrix = matrix[None, :]
        if matrix.ndim != 2 or matrix.shape[1] != self.dim:
            raise DimensionError(
                f"matrix of shape {matrix.shape} cannot multiply '{self.label}' (dim {self.dim}); "
                f"it needs {self.dim} columns"
            )
        return self._linear_map(matrix, f"{_fmt_mat(matrix)}@{self._wrapped_label()}")

    def __matmul__(self, other):
        raise ModelError(f"write matrix @ '{self.label}', not '{self.label}' @ matrix")

    def __getitem__(self, index):
        try:
            rows = np.atleast_1d(np.arange(self.dim)[index])
        except (IndexError, TypeError):
            raise DimensionError(
                f"'{self.label}' has dim {self.dim} (components 0 to {self.dim - 1}); "
                f"[{_fmt_index(index)}] is not a component, slice or integer array of it"
            ) from None
        if rows.size == 0:
            raise DimensionError(
                f"'{self.label}'[{_fmt_index(index)}] selects no component of dim {self.dim}"
            )
        selector = np.eye(self.dim)[rows]
        return self._linear_map(selector, f"{self._wrapped_label()}[{_fmt_index(index)}]")

    def __len__(self):
        return self.dim

    def __bool__(self):
        return True

    def __repr__(self):
        return f"<Expr {self.label} (dim {self.dim})>"

    def __str__(self):
        return self.label

    @property
    def is_affine(self) -> bool:
        return not self.nonlinear

    def slots(self) -> set:
        """Every node slot the expression depends on, inside nonlinear parts too."""
        found = set(self.terms)
        for _, part in self.nonlinear:
            for inp in part.inputs:
                found |= inp.slots()
        return found


def constant(value, what: str = "constant") -> Expr:
    value = np.atleast_1d(finite_array(value, what))
    if value.size == 0:
        raise DimensionError(f"{what} is empty; give a scalar or a vector of numbers")
    label = _fmt(float(value[0])) if np.all(value == value[0]) else _fmt_vec(value)
    return Expr(None, value.shape[0], {}, value, (), label, True)


def as_expr(value, dim: int | None = None, what: str = "expression") -> Expr:
    """Turn a node, an expression or a constant into an Expr (broadcasting scalars to dim)."""
    if isinstance(value, Expr):
        return value
    if isinstance(value, (Number, np.ndarray, list, tuple)):
        arr = finite_array(value, what)
        if arr.ndim == 0 and dim is not None:
            arr = np.full(dim, float(arr))
        if arr.ndim > 1:
            raise DimensionError(f"{what} must be a vector, not an array of shape {arr.shape}")
        return constant(arr, what)
    raise ModelError(
        f"{what} must be a node, an affine expression of nodes or a constant, not {type(value).__name__}"
    )


def stack(exprs: Sequence) -> Expr:
    """Concatenate expressions (or constants) into one longer expression."""
    exprs = [as_expr(e, what="stacked item") for e in exprs]
    if not exprs:
        raise ModelError("stack() needs at least one expression")
    dim = sum(e.dim for e in exprs)
    graph = Expr._merge_graph(*exprs)
    terms: dict = {}
    nonlinear = []
    const = []
    row = 0
    for e in exprs:
        place = np.zeros((dim, e.dim))
        place[row : row + e.dim] = np.eye(e.dim)
        for slot, coef in e.terms.items():
            terms[slot] = terms[slot] + place @ coef if slot in terms else place @ coef
        nonlinear += [(place @ c, part) for c, part in e.nonlinear]
        const.append(e.const)
        row += e.dim
    label = "[" + "; ".join(e.label for e in exprs) + "]"
    return Expr(graph, dim, terms, np.concatenate(const), nonlinear, label, True)


def _fmt(x: float) -> str:
    return f"{x:g}"


def _fmt_vec(v: np.ndarray) -> str:
    return "[" + ", ".join(_fmt(float(a)) for a in v) + "]"


def _fmt_mat(m: np.ndarray) -> str:
    if m.size <= 4:
        return "[" + "; ".join(", ".join(_fmt(float(a)) for a in row) for row in m) + "]"
    return f"A{m.shape[0]}x{m.shape[1]}"


def _fmt_index(index) -> str:
    if isinstance(index, slice):
        start = "" if index.start is None else index.start
        stop = "" if index.stop is None else index.stop
        return f"{start}:{stop}" + ("" if index.step is None else f":{index.step}")
    return str(index)
