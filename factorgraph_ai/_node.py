"""The records a graph declared node by node is made of: a Node, ``matrix @ node`` and a Factor.

A graph of 10^4 steps declared one call at a time holds tens of thousands of these, so each
is lean: a Node stores its name, kind, dim and orders and forms its expression parts
(``{(name, 0): I}`` and a zero constant, both shared read-only arrays) only when they are
read; ``matrix @ node`` keeps the node and one validated read-only copy of the matrix,
shared by every call with the same numbers (the graph's coefficient memo); a Factor is a
slotted record whose residual ``target - mean`` is formed at compile, not at declaration.
Fewer and smaller objects also keep Python's cyclic garbage collector, whose full
collections walk every live object, from growing the per-step cost with the graph.
"""

from __future__ import annotations

import functools

import numpy as np

from ._errors import DimensionError, ModelError
from ._expr import Expr, _fmt_mat, order_label
from ._noise import FamilyNoise

_F64 = np.dtype(np.float64)
COEFFICIENT_MEMO_LIMIT = 1024  # distinct matrices memoised per graph: bounded memory for time-varying F_t


@functools.cache
def identity(dim: int) -> np.ndarray:
    """One read-only identity per dim, shared by every node's coefficient: a graph declared
    node by node would otherwise allocate (and keep) a fresh np.eye per node."""
    eye = np.eye(dim)
    eye.setflags(write=False)
    return eye


@functools.cache
def zeros(dim: int) -> np.ndarray:
    """The shared read-only constant of a node (see identity)."""
    out = np.zeros(dim)
    out.setflags(write=False)
    return out


class Node(Expr):
    """A variable of the graph. Used in an expression, it stands for its order 0."""

    nonlinear = ()
    _atomic = True

    def __init__(self, graph, name: str, kind: str, dim: int, orders: int = 1):
        self.graph = graph
        self.name = self.label = name
        self.kind = kind
        self.dim = dim
        self.orders = orders

    @property
    def terms(self) -> dict:  # type: ignore[override]
        return {(self.name, 0): identity(self.dim)}

    @property
    def const(self) -> np.ndarray:  # type: ignore[override]
        return zeros(self.dim)

    def _linear_map(self, matrix: np.ndarray, label: str, atomic=True) -> Expr:
        """matrix @ node: the matrix is its one coefficient (matrix @ I, bit for bit, without
        the product), and its constant the shared zeros. ``matrix`` is the caller's own copy."""
        out = matrix.shape[0]
        return Expr(self.graph, out, {(self.name, 0): matrix}, zeros(out), (), label, atomic)

    def __rmatmul__(self, matrix):
        """``F @ x``, the hot call of a graph declared node by node: a float matrix whose
        numbers this graph has validated before is looked up by its bytes (an exact contents
        match, so refilling the caller's array afterwards changes nothing), anything else is
        checked and copied as for every expression."""
        if type(matrix) is np.ndarray and matrix.dtype is _F64 and matrix.ndim == 2:
            memo = self.graph._coefficients
            key = (matrix.shape, matrix.tobytes())
            known = memo.get(key)
            if known is not None and known.shape[1] == self.dim:
                return MappedNode(self, known)
            coef = Expr.__rmatmul__(self, matrix).terms[(self.name, 0)]  # checked and copied
            coef.setflags(write=False)
            if len(memo) < COEFFICIENT_MEMO_LIMIT:
                memo[key] = coef
            return MappedNode(self, coef)
        return Expr.__rmatmul__(self, matrix)

    def d(self, k: int) -> Expr:
        """The k-th generalised order of a latent (mu, mu', mu'' for k = 0, 1, 2)."""
        if not isinstance(k, (int, np.integer)) or k < 0:
            raise ModelError(f"node '{self.name}': d() takes an order 0, 1, 2, ..., not {k!r}")
        if k >= self.orders:
            what = (
                "an input has only order 0"
                if self.kind != "latent"
                else f"it was declared with orders={self.orders}"
            )
            raise DimensionError(f"node '{self.name}' has no order {k}: {what}")
        if k == 0:
            return self
        return Expr(
            self.graph,
            self.dim,
            {(self.name, k): np.eye(self.dim)},
            np.zeros(self.dim),
            (),
            order_label(self.name, k),
            True,
        )

    @property
    def size(self) -> int:
        """Entries of this node in a packed vector: dim times orders."""
        return self.dim * self.orders

    def __repr__(self):
        extra = f", orders={self.orders}" if self.orders > 1 else ""
        return f"<{self.kind} node '{self.name}' dim={self.dim}{extra}>"


class MappedNode(Expr):
    """``matrix @ node`` with a validated, read-only, shared matrix; its label is formed when
    it is read (printing), not at declaration."""

    nonlinear = ()
    _atomic = True

    def __init__(self, node: Node, matrix: np.ndarray):
        self.graph = node.graph
        self.node = node
        self.matrix = matrix
        self.dim = matrix.shape[0]

    @property
    def terms(self) -> dict:  # type: ignore[override]
        return {(self.node.name, 0): self.matrix}

    @property
    def const(self) -> np.ndarray:  # type: ignore[override]
        return zeros(self.dim)

    @property
    def label(self) -> str:  # type: ignore[override]
        return f"{_fmt_mat(self.matrix)}@{self.node.name}"


class Factor:
    """A Gaussian factor N(target; mean, Sigma): data, not a subclass (its fields are read, not rewritten).

    A family factor (``count`` set) is ``count`` factors at once, members ``name[t]``, with
    target and mean FamilyExprs and a shared Noise or a per-member FamilyNoise.
    """

    # plain slots: declaring 10^4 factors one call at a time, and compiling them, read and
    # write these a few times each (a frozen dataclass's object.__setattr__ per field cost
    # 0.7 us of a 3 us gaussian() call, a read-only property 60 ns per read). Treat them as
    # read-only: compile() caches its result by the graph's node and factor counts.
    __slots__ = ("name", "target", "_mean", "_coef", "noise", "count", "_residual")
    _coef: np.ndarray | None  # M of ``M @ node`` when _mean is that node's name, else None

    def __init__(self, name: str, target, mean, noise, count: int | None = None):
        self.name = name
        self.target = target
        if type(mean) is MappedNode and mean.graph is target.graph:
            # ``M @ node`` kept as the node's name and M: a str and an array, which the cyclic
            # collector does not track (a (name, M) tuple was tracked until a collection
            # untracked it, and counted towards triggering one: 6 such objects a step, now 4)
            self._mean, self._coef = mean.node.name, mean.matrix
        else:
            self._mean, self._coef = mean, None
        self.noise = noise
        self.count = count
        self._residual = None

    @property
    def mean(self):
        """The mean: an Expr, FamilyExpr or Nonlinear (``M @ node`` is rebuilt from its parts)."""
        mean = self._mean
        if type(mean) is str:
            return MappedNode(self.target.graph.nodes[mean], self._coef)
        return mean

    def node_pair(self):
        """(target node, mean node, the mean's coefficient) of ``node ~ N(M @ other, ...)`` or
        ``node ~ N(other, ...)`` over two different single nodes, whose residual is
        ``I @ node - M @ other`` with a zero constant; None for every other factor."""
        target, mean = self.target, self._mean
        if type(target) is not Node:
            return None
        if type(mean) is str:
            other, coef = target.graph.nodes[mean], self._coef
        elif type(mean) is Node:
            other, coef = mean, identity(mean.dim)
        else:
            return None
        return None if other.name == target.name else (target, other, coef)

    def __repr__(self):
        members = "" if self.count is None else f", count={self.count}"
        return f"Factor(name={self.name!r}, target={self.target.label!r}, mean={self.mean.label!r}{members})"

    @property
    def residual(self):
        """target - mean, formed once (compile and the GTSAM bridge read it several times)."""
        if self._residual is None:
            self._residual = self.target - self.mean
        return self._residual

    @property
    def is_affine(self) -> bool:
        """No nonlinear part in target or mean (read without forming the residual)."""
        mean = self._mean
        return not (self.target.nonlinear or (not isinstance(mean, str) and mean.nonlinear))

    @property
    def dim(self) -> int:
        """Rows of one member's residual."""
        return self.target.dim

    @property
    def members(self) -> int:
        return 1 if self.count is None else self.count

    @property
    def size(self) -> int:
        """Rows of all members' residuals."""
        return self.target.dim if self.count is None else self.count * self.target.dim

    @property
    def logdet_covariance(self) -> float:
        """ln|Sigma| summed over the members."""
        noise = self.noise
        if self.count is None:
            return noise.logdet_covariance  # one factor's Noise (1 * ln|Sigma|, exactly)
        if isinstance(noise, FamilyNoise):
            return noise.logdet_covariance
        return self.count * noise.logdet_covariance

    def node_names(self) -> list[str]:
        return sorted({name for name, _ in self.residual.slots()})
