"""A one-step template of a windowed graph, compiled once and read as quadratics.

A template is a FactorGraph of one time step: its latents are the *carried-in* nodes (the
previous step's values, e.g. ``x_prev``) and the step's own *window* nodes (``x``, ``u``);
``carry={"x_prev": "x"}`` says that ``x_prev`` of step k is ``x`` of step k-1. Its factors
split in two parts, each compiled once over the same nodes:

- the *link* part: the factors that touch a carried-in node (dynamics), which join the
  step's window block r_k to the previous one, r_{k-1};
- the *own* part: the factors on the step's window nodes only (sensors, goals, costs).

Each part is read as a quadratic in the template's coordinates z = [c; r] (carried-in
entries c in the carry's order, then the window nodes in declaration order): the energy
is 1/2 z' H z + z' q up to a constant. For an affine part H is fixed and q = G w + g0 is
affine in the step's inputs w, both read once here from the compiled free energy's public
hessian() and gradient(); a nonlinear part is linearised (Gauss-Newton) at a point, and q
is then the linear term in absolute coordinates, gradient - H z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._errors import DataError, DimensionError, IndeterminateError, ModelError, UnknownNodeError
from ._graph import FactorGraph
from .values import float_array

#: an eigenvalue below this fraction of the largest is taken as a free direction
_FREE = 1e-12


@dataclass(frozen=True)
class Block:
    """Where a node sits in a packed vector."""

    name: str
    start: int
    size: int

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.size)


class Coordinates:
    """Our packing of a graph's latents (z) and inputs (w): blocks in a chosen order."""

    def __init__(self, z_blocks: list[Block], w_blocks: list[Block]):
        self.z_blocks, self.w_blocks = z_blocks, w_blocks
        self.n = sum(b.size for b in z_blocks)
        self.nw = sum(b.size for b in w_blocks)

    def beliefs(self, z: np.ndarray) -> dict:
        return {b.name: z[..., b.slice] for b in self.z_blocks}

    def data(self, w: np.ndarray) -> dict:
        return {b.name: w[..., b.slice] for b in self.w_blocks}


class TemplatePart:
    """A compiled graph (a template's link or own part, or an extra fragment), read as
    quadratics in the coordinates ``coords`` (z = [c; r] for a template)."""

    def __init__(self, coords: Coordinates, graph: FactorGraph):
        self.coords = coords
        self.fe = graph.compile(backend="dense")  # one step: a few dozen entries at most
        self.is_affine = bool(self.fe.is_affine)
        self._perm = self._permutation()
        if self.is_affine:
            self.H, self.G, self.g0 = self._affine_maps()

    def _permutation(self) -> np.ndarray:
        """perm[i] = the compiled packing's index of our entry i (read by packing a probe)."""
        t = self.coords
        probe = t.beliefs(np.arange(t.n, dtype=float))
        packed, _ = self.fe.pack_beliefs(probe)
        return np.argsort(packed.astype(int))

    def _affine_maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = self.coords
        hessian = np.asarray(self.fe.hessian(), dtype=float)[np.ix_(self._perm, self._perm)]
        w = np.vstack([np.zeros(t.nw), np.eye(t.nw)])  # the origin, then each input's unit vector
        grad = self._gradient(np.zeros((len(w), t.n)), w)
        return 0.5 * (hessian + hessian.T), (grad[1:] - grad[0]).T, grad[0]

    def _gradient(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        t = self.coords
        grads = self.fe.gradient(t.beliefs(z), t.data(w))
        return np.concatenate([grads[b.name] for b in t.z_blocks], axis=-1)

    def quadratic(self, z: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H [B, n, n], q [B, n]) at points z [B, n] with inputs w [B, nw]: the energy near z is
        1/2 v' H v + v' q in absolute coordinates v (exact for an affine part)."""
        if self.is_affine:
            return np.broadcast_to(self.H, (len(z),) + self.H.shape), w @ self.G.T + self.g0
        t = self.coords
        hessian = np.asarray(self.fe.hessian(t.beliefs(z), t.data(w)), dtype=float)
        hessian = hessian.reshape((len(z), t.n, t.n))[:, self._perm][:, :, self._perm]
        hessian = 0.5 * (hessian + np.swapaxes(hessian, 1, 2))
        grad = self._gradient(z, w)
        return hessian, grad - np.einsum("bij,bj->bi", hessian, z)


class StepTemplate:
    """A one-step FactorGraph with its carry, split into link and own parts (see module)."""

    def __init__(self, graph: FactorGraph, carry: dict, owner: str):
        if not isinstance(graph, FactorGraph):
            raise ModelError(f"{owner}: the template must be a FactorGraph, got {type(graph).__name__}")
        self.graph, self.owner = graph, owner
        self.carry = _check_carry(graph, carry, owner)
        self.window_names = [n.name for n in graph.latents if n.name not in self.carry]
        self.c_blocks = _blocks([graph.node(c) for c in self.carry], 0)
        self.nc = sum(b.size for b in self.c_blocks)
        self.r_blocks = _blocks([graph.node(r) for r in self.window_names], 0)
        self.nr = sum(b.size for b in self.r_blocks)
        self.n = self.nc + self.nr
        self.z_blocks = self.c_blocks + [Block(b.name, b.start + self.nc, b.size) for b in self.r_blocks]
        self.w_blocks = _blocks(graph.inputs, 0)
        self.nw = sum(b.size for b in self.w_blocks)
        self.coords = Coordinates(self.z_blocks, self.w_blocks)
        self.r_index = {b.name: b for b in self.r_blocks}
        self.select = np.concatenate(
            [np.arange(self.r_index[s].slice.start, self.r_index[s].slice.stop) for s in self.carry.values()]
            or [np.zeros(0, int)]
        ).astype(int)
        link, own = _split_factors(graph, set(self.carry))
        self.link = TemplatePart(self.coords, _subgraph(graph, link, "link")) if link else None
        self.own = TemplatePart(self.coords, _subgraph(graph, own, "own")) if own else None
        self.is_affine = all(p is None or p.is_affine for p in (self.link, self.own))

    # -- packing ------------------------------------------------------------------------------
    def pack_inputs(self, values: dict, what: str) -> np.ndarray:
        """One step's inputs as w [nw]; a DataError names a missing, misshapen or non-finite one."""
        if not isinstance(values, dict):
            raise DataError(
                f"{what}: data must be a dict from input name to array, got {type(values).__name__}"
            )
        parts = []
        for b in self.w_blocks:
            if b.name not in values:
                known = ", ".join(repr(x.name) for x in self.w_blocks)
                raise DataError(
                    f"{what}: data miss input '{b.name}' of template '{self.graph.name}' ({known})"
                )
            arr = float_array(values[b.name], f"{what}: data['{b.name}']")
            if arr.shape != (b.size,):
                parts.append(vector(arr, b.size, f"{what}: data['{b.name}']"))
            else:
                parts.append(arr)
        w = np.concatenate(parts) if len(parts) != 1 else parts[0].copy()
        if not np.isfinite(w).all():  # one check for all inputs; then name the culprit
            for b, arr in zip(self.w_blocks, parts):
                vector(arr, b.size, f"{what}: data['{b.name}']")
        return w

    def pair_coordinates(self, r_prev: np.ndarray, r: np.ndarray) -> np.ndarray:
        """z [B, n] of steps whose carried-in entries are the previous window blocks' sources."""
        return np.concatenate([r_prev[..., self.select], r], axis=-1)

    def to_pair(self, h: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A quadratic in z = [c; r] as one in [r_prev; r] (c = r_prev[select])."""
        t = np.zeros((self.n, 2 * self.nr))
        t[np.arange(self.nc), self.select] = 1.0
        t[self.nc :, self.nr :] = np.eye(self.nr)
        return np.swapaxes(t, 0, 1) @ h @ t, q @ t

    def window_block(self, name: str) -> Block:
        if name in self.r_index:
            return self.r_index[name]
        if name in self.carry:
            raise UnknownNodeError(
                f"{self.owner}: '{name}' is carried in (it is '{self.carry[name]}' one step earlier); "
                f"ask for '{self.carry[name]}' with lag + 1"
            )
        raise UnknownNodeError(
            f"{self.owner}: template '{self.graph.name}' has no window latent '{name}' "
            f"(window latents: {', '.join(self.window_names)})"
        )

    def check_determined(self, h: np.ndarray, where: str) -> None:
        """An IndeterminateError naming the window nodes that h [nr, nr] leaves free."""
        free = free_nodes(h, self.r_blocks)
        if free:
            raise IndeterminateError(
                f"{self.owner}: template '{self.graph.name}' leaves {', '.join(repr(f) for f in free)} "
                f"undetermined {where}; add a factor (a sensor, a dynamics or a weak prior) on it"
            )


def vector(value, size: int, what: str) -> np.ndarray:
    """A finite float vector of ``size`` entries (a scalar for size 1), else a named DataError."""
    arr = float_array(value, what)
    if arr.ndim == 0 and size == 1:
        arr = arr.reshape(1)
    if arr.shape != (size,):
        raise DimensionError(f"{what} has shape {arr.shape}; expected [{size}]")
    if not np.isfinite(arr).all():
        raise DataError(f"{what} contains NaN or inf; nothing was committed")
    return arr


def free_nodes(h: np.ndarray, blocks: list[Block]) -> list[str]:
    """Names of the blocks that the null space of the symmetric PSD h moves."""
    values, vectors = np.linalg.eigh(0.5 * (h + h.T))
    scale = max(float(np.max(np.abs(values))), 1e-300)
    null = vectors[:, values <= _FREE * scale]
    return [b.name for b in blocks if null.size and np.abs(null[b.slice]).max() > 1e-8]


def _check_carry(graph: FactorGraph, carry, owner: str) -> dict:
    if not isinstance(carry, dict) or not carry:
        raise ModelError(f"{owner}: carry must be a non-empty dict like {{'x_prev': 'x'}}, got {carry!r}")
    latents = {n.name: n for n in graph.latents}
    for target, source in carry.items():
        for role, name in (("carried-in node", target), ("carried node", source)):
            if name not in graph.nodes:
                raise UnknownNodeError(
                    f"{owner}: carry names {role} '{name}', which is no node of template "
                    f"'{graph.name}' (latents: {', '.join(latents) or 'none'})"
                )
            if name not in latents:
                raise ModelError(
                    f"{owner}: carry's '{name}' is a {graph.node(name).kind} input, not a latent"
                )
            if graph.node(name).is_family:
                raise ModelError(f"{owner}: '{name}' is a family; a template declares single nodes")
        if source in carry:
            raise ModelError(
                f"{owner}: carry's source '{source}' is itself carried in; chain one step at a time"
            )
        if latents[target].size != latents[source].size:
            raise DimensionError(
                f"{owner}: carry '{target}' <- '{source}' joins {latents[target].size} entries to "
                f"{latents[source].size}; the two nodes must have the same dim and orders"
            )
    if len(set(carry.values())) != len(carry):
        raise ModelError(f"{owner}: carry maps two carried-in nodes from one node: {carry}")
    if any(n.is_family for n in graph.nodes.values()):
        raise ModelError(
            f"{owner}: template '{graph.name}' has a family; a template declares one step's nodes"
        )
    return dict(carry)


def _split_factors(graph: FactorGraph, carried: set) -> tuple[list, list]:
    link = [f for f in graph.factors if carried & set(f.node_names())]
    own = [f for f in graph.factors if not carried & set(f.node_names())]
    return link, own


def _subgraph(graph: FactorGraph, factors: list, label: str) -> FactorGraph:
    """The template's nodes with some of its factors: one packing for both parts. The
    factors are the template's own (already checked), shared, not re-declared."""
    sub = FactorGraph(f"{graph.name} ({label})")
    sub.nodes = dict(graph.nodes)
    for factor in factors:
        sub.factors.append(factor)
        sub._factor_names.add(factor.name)
    return sub


def _blocks(nodes, start: int) -> list[Block]:
    out, offset = [], start
    for node in nodes:
        out.append(Block(node.name, offset, node.size))
        offset += node.size
    return out
