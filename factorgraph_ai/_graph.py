"""Declaring a generative model: nodes and Gaussian factors, structure only, no numbers."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ._errors import DimensionError, DuplicateNameError, ForeignNodeError, ModelError, UnknownNodeError
from ._expr import Expr, as_expr, order_label
from ._noise import Noise, parse_noise

if TYPE_CHECKING:  # the compile module imports this one
    import networkx as nx

    from ._compile import FreeEnergy

KINDS = ("latent", "observed", "given")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class Node(Expr):
    """A variable of the graph. Used in an expression, it stands for its order 0."""

    def __init__(self, graph: FactorGraph, name: str, kind: str, dim: int, orders: int = 1):
        self.name = name
        self.kind = kind
        self.orders = orders
        super().__init__(graph, dim, {(name, 0): np.eye(dim)}, np.zeros(dim), (), name, True)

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


@dataclass(frozen=True)
class Factor:
    """A Gaussian factor N(target; mean, Sigma): data, not a subclass."""

    name: str
    target: Expr
    mean: Expr
    noise: Noise

    @property
    def residual(self) -> Expr:
        return self.target - self.mean

    @property
    def dim(self) -> int:
        return self.target.dim

    def node_names(self) -> list[str]:
        names = []
        for name, _ in sorted(self.residual.slots(), key=lambda s: s):
            if name not in names:
                names.append(name)
        return names


class FactorGraph:
    """A generative model: latent, observed and given nodes joined by Gaussian factors."""

    def __init__(self, name: str = "model"):
        self.name = name
        self.nodes: dict[str, Node] = {}
        self.factors: list[Factor] = []

    # -- nodes -----------------------------------------------------------------------------
    def _add_node(self, name: str, kind: str, dim: int, orders: int = 1) -> Node:
        if not isinstance(name, str) or not _NAME.match(name):
            raise ModelError(f"node name {name!r} must be an identifier (letters, digits, underscore)")
        if name in self.nodes:
            raise DuplicateNameError(
                f"graph '{self.name}' already has a node named '{name}'; pick another name"
            )
        if name in {f.name for f in self.factors}:
            raise DuplicateNameError(f"graph '{self.name}' already has a factor named '{name}'")
        if not isinstance(dim, (int, np.integer)) or dim < 1:
            raise DimensionError(f"node '{name}': dim must be a positive integer, got {dim!r}")
        if not isinstance(orders, (int, np.integer)) or orders < 1:
            raise DimensionError(f"node '{name}': orders must be a positive integer, got {orders!r}")
        node = Node(self, name, kind, int(dim), int(orders))
        self.nodes[name] = node
        return node

    def latent(self, name: str, dim: int, orders: int = 1) -> Node:
        """A belief to infer. ``orders=k`` carries k generalised orders, ``x.d(0) ... x.d(k-1)``."""
        return self._add_node(name, "latent", dim, orders)

    def observed(self, name: str, dim: int) -> Node:
        """Sensor data, clamped when the free energy is evaluated."""
        return self._add_node(name, "observed", dim)

    def given(self, name: str, dim: int) -> Node:
        """A given input: a prediction, a goal, an integral state, a previous action."""
        return self._add_node(name, "given", dim)

    def node(self, name: str) -> Node:
        if name not in self.nodes:
            known = ", ".join(self.nodes) or "none yet"
            raise UnknownNodeError(f"graph '{self.name}' has no node '{name}' (nodes: {known})")
        return self.nodes[name]

    def __getitem__(self, name: str) -> Node:
        return self.node(name)

    @property
    def latents(self) -> list[Node]:
        return [n for n in self.nodes.values() if n.kind == "latent"]

    @property
    def inputs(self) -> list[Node]:
        return [n for n in self.nodes.values() if n.kind != "latent"]

    # -- factors -----------------------------------------------------------------------------
    def gaussian(
        self, target, mean=0.0, variance=None, precision=None, covariance=None, name: str | None = None
    ) -> Factor:
        """Add N(target; mean, Sigma); give one of variance=, precision= or covariance=."""
        if name is None:
            name = f"f{len(self.factors)}"
        if any(f.name == name for f in self.factors) or name in self.nodes:
            raise DuplicateNameError(f"graph '{self.name}' already has a factor or node named '{name}'")
        if isinstance(target, str):
            target = self.node(target)
        target = as_expr(target, what=f"factor '{name}': target")
        if not target.is_affine:
            raise ModelError(
                f"factor '{name}': the target must be affine; put the nonlinear function in mean="
            )
        mean = as_expr(mean, dim=target.dim, what=f"factor '{name}': mean")
        if mean.dim != target.dim:
            raise DimensionError(
                f"factor '{name}': target '{target.label}' has dim {target.dim} but mean "
                f"'{mean.label}' has dim "
                f"{mean.dim}; slice, stack or multiply by a matrix so they match"
            )
        for expr in (target, mean):
            self._check_membership(expr, name)
        if not (target.slots() | mean.slots()):
            raise ModelError(f"factor '{name}' involves no node; its target or mean must use one")
        noise = parse_noise(name, target.dim, variance, precision, covariance)
        factor = Factor(name, target, mean, noise)
        self.factors.append(factor)
        return factor

    def _check_membership(self, expr: Expr, factor: str) -> None:
        if expr.graph is not None and expr.graph is not self:
            raise ForeignNodeError(
                f"factor '{factor}' uses '{expr.label}' from graph '{expr.graph.name}', "
                f"not from '{self.name}'; "
                "declare the node in this graph"
            )
        for node_name, _ in expr.slots():
            if node_name not in self.nodes:
                raise UnknownNodeError(f"factor '{factor}' uses unknown node '{node_name}'")

    def compile(self) -> FreeEnergy:
        """Compile the factors into a FreeEnergy: fixed matrices for the affine part."""
        from ._compile import FreeEnergy

        return FreeEnergy(self)

    # -- drawing (data before pixels) ------------------------------------------------------
    def to_networkx(self) -> nx.Graph:
        from ._draw import to_networkx

        return to_networkx(self)

    def to_dot(self) -> str:
        from ._draw import to_dot

        return to_dot(self)

    def draw(self, path: str | os.PathLike | None = None, ax: Any = None, title: str | None = None) -> Any:
        from ._draw import draw

        return draw(self, path, ax=ax, title=title)

    def __repr__(self):
        return f"<FactorGraph '{self.name}': {len(self.nodes)} nodes, {len(self.factors)} factors>"
