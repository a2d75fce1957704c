"""Declaring a generative model: nodes and Gaussian factors, structure only, no numbers."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np

from ._errors import DimensionError, DuplicateNameError, ForeignNodeError, ModelError, UnknownNodeError
from ._expr import Expr, as_expr
from ._family import Family, FamilyExpr, as_family
from ._node import Factor, MappedNode, Node
from ._noise import (
    Noise,
    is_per_member,
    one_noise,
    parse_family_noise,
    parse_noise_cached,
)

if TYPE_CHECKING:  # the compile module imports this one
    import networkx as nx

    from ._compile import FreeEnergy

KINDS = ("latent", "observed", "given")
_F64 = np.dtype(np.float64)
_NODE_MEANS = (Node, MappedNode)  # the means of gaussian()'s hot path (a graph declared node by node)


class FactorGraph:
    """A generative model: latent, observed and given nodes joined by Gaussian factors."""

    def __init__(self, name: str = "model"):
        self.name = name
        self.nodes: dict[str, Node | Family] = {}
        self.factors: list[Factor] = []
        self._factor_names: set[str] = set()  # a set, so declaring is linear in the graph's size
        self._compiled: dict = {}
        self._noise_cache: dict = {}  # value -> parsed Noise (see _noise.parse_noise_cached)
        self._coefficients: dict = {}  # (shape, bytes) -> validated read-only matrix (see _node)

    # -- nodes -----------------------------------------------------------------------------
    def _add_node(self, name: str, kind: str, dim: int, orders: int = 1, count: int | None = None):
        if not isinstance(name, str) or not (name.isascii() and name.isidentifier()):
            raise ModelError(f"node name {name!r} must be an identifier (letters, digits, underscore)")
        if name in self.nodes:
            raise DuplicateNameError(
                f"graph '{self.name}' already has a node named '{name}'; pick another name"
            )
        if name in self._factor_names:
            raise DuplicateNameError(f"graph '{self.name}' already has a factor named '{name}'")
        if type(dim) is int and dim > 0 and orders == 1 and type(orders) is int and count is None:
            single = self.nodes[name] = Node(self, name, kind, dim, 1)  # the common case, checked
            return single
        if not isinstance(dim, (int, np.integer)) or dim < 1:
            raise DimensionError(f"node '{name}': dim must be a positive integer, got {dim!r}")
        if not isinstance(orders, (int, np.integer)) or orders < 1:
            raise DimensionError(f"node '{name}': orders must be a positive integer, got {orders!r}")
        if count is not None and (not isinstance(count, (int, np.integer)) or count < 1):
            raise DimensionError(f"family '{name}': count must be a positive integer, got {count!r}")
        node: Node | Family
        if count is None:
            node = Node(self, name, kind, int(dim), int(orders))
        else:
            node = Family(self, name, kind, int(dim), int(count), int(orders))
        self.nodes[name] = node
        return node

    def latent(self, name: str, dim: int, orders: int = 1, count: int | None = None) -> Any:
        """A belief to infer. ``orders=k`` carries k generalised orders, ``x.d(0) ... x.d(k-1)``.

        ``count=N`` declares a family of N latents ``name[0] ... name[N-1]`` (see _family)."""
        return self._add_node(name, "latent", dim, orders, count)

    def observed(self, name: str, dim: int, count: int | None = None) -> Any:
        """Sensor data, clamped when the free energy is evaluated; ``count=N`` for a family."""
        return self._add_node(name, "observed", dim, count=count)

    def given(self, name: str, dim: int, count: int | None = None) -> Any:
        """A given input: a prediction, a goal, an integral state, a previous action."""
        return self._add_node(name, "given", dim, count=count)

    def node(self, name: str) -> Any:
        if name not in self.nodes:
            known = ", ".join(self.nodes) or "none yet"
            raise UnknownNodeError(f"graph '{self.name}' has no node '{name}' (nodes: {known})")
        return self.nodes[name]

    def __getitem__(self, name: str) -> Any:
        return self.node(name)

    @property
    def latents(self) -> list[Any]:
        return [n for n in self.nodes.values() if n.kind == "latent"]

    @property
    def inputs(self) -> list[Any]:
        return [n for n in self.nodes.values() if n.kind != "latent"]

    # -- factors -----------------------------------------------------------------------------
    def gaussian(
        self,
        target,
        mean=0.0,
        variance=None,
        precision=None,
        covariance=None,
        name: str | None = None,
        sigma=None,
    ) -> Factor:
        """Add N(target; mean, Sigma); give exactly one of variance=, precision=, covariance= or
        sigma= (a standard deviation, as GTSAM's noiseModel.Isotropic.Sigma: variance sigma**2).

        Each is a scalar (the same for every component) or a vector (per component);
        variance, precision and covariance may also be a full matrix. Over a family expression
        it adds one factor per member, paired by position; the noise may then be per member
        ([count, d] variances or sigmas, or [count, d, d] matrices). Means, targets and
        matrices are copied here, so refilling the arrays passed in changes no factor."""
        if name is None:
            name = f"f{len(self.factors)}"
        if name in self._factor_names or name in self.nodes:
            raise DuplicateNameError(f"graph '{self.name}' already has a factor or node named '{name}'")
        if (
            type(target) is Node
            and type(mean) in _NODE_MEANS
            and target.graph is self
            and mean.graph is self
            and mean.dim == target.dim
        ):  # node ~ N(M @ node) of this graph, affine and of matching dims: nothing else to check
            noise = self._node_noise(name, target.dim, variance, precision, covariance, sigma)
            factor = Factor(name, target, mean, noise)
        else:
            factor = self._checked_factor(name, target, mean, (variance, precision, covariance, sigma))
        self.factors.append(factor)
        self._factor_names.add(name)
        return factor

    def _node_noise(self, name: str, dim: int, variance, precision, covariance, sigma) -> Noise:
        """parse_noise_cached for gaussian()'s hot path (a graph declared node by node passes
        the same Q and R at every step): one float64 array given as covariance= or variance= is
        looked up by parse_noise_cached's own key, without its call chain."""
        if covariance is not None and variance is None and precision is None and sigma is None:
            kind, value = "covariance", covariance
        elif variance is not None and covariance is None and precision is None and sigma is None:
            kind, value = "variance", variance
        else:
            kind, value = one_noise(name, variance, precision, covariance, sigma)
        if type(value) is np.ndarray and value.dtype is _F64:
            noise = self._noise_cache.get((kind, dim, value.shape, value.tobytes()))
            if noise is not None:
                return noise
        return parse_noise_cached(self._noise_cache, name, dim, kind, value)

    def _checked_factor(self, name: str, target, mean, given: tuple) -> Factor:
        """Every factor but gaussian()'s hot path: a node named by a string, an expression,
        a constant, a family or a nonlinear mean, checked before anything is added."""
        if isinstance(target, str):
            target = self.node(target)
        noise = one_noise(name, *given)
        if isinstance(target, FamilyExpr) or isinstance(mean, FamilyExpr):
            return self._family_factor(name, target, mean, noise)
        return self._single_factor(name, target, mean, noise)

    def _single_factor(self, name, target, mean, noise_given) -> Factor:
        if not isinstance(target, Expr):  # the message is formed only when it is needed
            target = as_expr(target, what=f"factor '{name}': target")
        if target.nonlinear:
            self._check_affine_target(name, target)
        if not isinstance(mean, Expr):
            mean = as_expr(mean, dim=target.dim, what=f"factor '{name}': mean")
        if mean.dim != target.dim:
            raise DimensionError(
                f"factor '{name}': target '{target.label}' has dim {target.dim} but mean "
                f"'{mean.label}' has dim "
                f"{mean.dim}; slice, stack or multiply by a matrix so they match"
            )
        if target.graph is not self or mean.graph is not self or mean.nonlinear:
            self._check_nodes(name, target, mean)  # else: affine, of this graph, so it has nodes
        noise = parse_noise_cached(self._noise_cache, name, target.dim, *noise_given)
        return Factor(name, target, mean, noise)

    def _family_factor(self, name, target, mean, noise_given) -> Factor:
        lead = target if isinstance(target, FamilyExpr) else mean
        dim = (
            lead.dim
            if isinstance(target, FamilyExpr)
            else as_expr(target, what=f"factor '{name}': target").dim
        )
        target = as_family(target, lead.count, dim, f"factor '{name}': target")
        mean = as_family(mean, lead.count, dim, f"factor '{name}': mean")
        if mean.count != target.count:
            raise DimensionError(
                f"factor '{name}': target '{target.label}' has {target.count} members but mean "
                f"'{mean.label}' has {mean.count}; families pair by position, so slice them to one length"
            )
        if mean.dim != target.dim:
            raise DimensionError(
                f"factor '{name}': target '{target.label}' has dim {target.dim} but mean '{mean.label}' "
                f"has dim {mean.dim}; multiply by a matrix so they match"
            )
        self._check_affine_target(name, target)
        self._check_nodes(name, target, mean)
        noise = self._family_noise(name, target.dim, target.count, noise_given)
        return Factor(name, target, mean, noise, target.count)

    def _family_noise(self, name, dim, count, noise_given):
        if is_per_member(noise_given[1], dim, count):
            return parse_family_noise(name, dim, count, *noise_given)
        return parse_noise_cached(self._noise_cache, name, dim, *noise_given)

    @staticmethod
    def _check_affine_target(name, target) -> None:
        if not target.is_affine:
            raise ModelError(
                f"factor '{name}': the target must be affine; put the nonlinear function in mean="
            )

    def _check_nodes(self, name, target, mean) -> None:
        for expr in (target, mean):
            self._check_membership(expr, name)
        if not (target.slots() | mean.slots()):
            raise ModelError(f"factor '{name}' involves no node; its target or mean must use one")

    def _check_membership(self, expr: Expr, factor: str) -> None:
        if expr.graph is not None and expr.graph is not self:
            raise ForeignNodeError(
                f"factor '{factor}' uses '{expr.label}' from graph '{expr.graph.name}', "
                f"not from '{self.name}'; "
                "declare the node in this graph"
            )
        if expr.graph is self and not expr.nonlinear:
            return  # its nodes were declared here (a graph never drops a node)
        for node_name, _ in expr.slots():
            if node_name not in self.nodes:
                raise UnknownNodeError(f"factor '{factor}' uses unknown node '{node_name}'")

    def compile(self, backend: str = "auto") -> FreeEnergy:
        """Compile the factors into a FreeEnergy: fixed matrices for the affine part.

        ``backend``: "dense" (precomposed dense maps, the controller tick), "sparse" (sparse
        structure and a sparse factorisation, for large graphs) or "auto" (dense while the
        graph is small, see FreeEnergy.DENSE_LIMIT). The result is cached until the graph
        changes, so gtsam_check and a second compile() do not compile again."""
        from ._compile import FreeEnergy

        version = (len(self.nodes), len(self.factors))
        cached = self._compiled.get(backend)
        if cached is None or cached[0] != version:
            cached = (version, FreeEnergy(self, backend=backend))
            self._compiled[backend] = cached
        return cached[1]

    # -- drawing (data before pixels) ------------------------------------------------------
    def to_networkx(self) -> nx.Graph:
        from ._draw import to_networkx

        return to_networkx(self)

    def to_dot(self) -> str:
        from ._draw import to_dot

        return to_dot(self)

    def draw(
        self,
        path: str | os.PathLike | None = None,
        ax: Any = None,
        title: str | None = None,
        engine: str = "matplotlib",
    ) -> Any:
        """Draw the graph with matplotlib, or with graphviz's dot (``engine="graphviz"``)."""
        from ._draw import draw

        return draw(self, path, ax=ax, title=title, engine=engine)

    def __repr__(self):
        return f"<FactorGraph '{self.name}': {len(self.nodes)} nodes, {len(self.factors)} factors>"
