"""The compiled free energy: a thin facade over a dense or a sparse backend.

With r = A z + B w + c (all factors' residuals stacked) and P the block-diagonal
precision, F = 1/2 r' P r + 1/2 sum ln|Sigma|. ``FreeEnergy`` packs named beliefs and
data, checks them, and hands packed arrays to its backend (as theseus and GTSAM keep their
linear solvers apart from the optimiser):

- :class:`~factorgraph_ai._dense.DenseBackend`: dense arrays, for small graphs; an affine
  graph also has the precomposed maps a controller's tick folds in (``fe.maps``);
- :class:`~factorgraph_ai._sparse_backend.SparseBackend`: sparse maps and one LDL'
  factorisation, for large graphs; nothing it stores grows with the square of the graph.

Both handle affine and nonlinear means. "auto" picks dense up to DENSE_LIMIT packed
latent entries (NONLINEAR_DENSE_LIMIT with nonlinear means), sparse above.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator, Mapping
from functools import cached_property
from operator import attrgetter
from typing import Protocol

import numpy as np

from ._assemble import Assembly, assemble
from ._dense import DenseBackend
from ._descent import AffineStep, conditional_mode, descend, descent_step
from ._determinacy import check_determined
from ._errors import BackendError, CovarianceTooLargeError, DataError
from ._layout import Layout
from ._maps import AffineMaps, GradientMaps
from ._sparse import byte_size, check_full_size
from ._sparse_backend import SparseBackend

_IS_AFFINE = attrgetter("is_affine")

BACKENDS = ("auto", "dense", "sparse")
__all__ = ["FreeEnergy", "GradientMaps", "AffineMaps", "Backend", "BACKENDS"]


class Backend(Protocol):
    """What FreeEnergy asks of a backend, on packed arrays z [..., nz] and w [..., nw]."""

    name: str
    layout: Layout
    is_affine: bool
    log_norm: float
    rows: Mapping[str, slice]  # factor name -> its rows (a lazily formed name -> slice map)
    undetermined: list[str]

    @property
    def maps(self) -> AffineMaps | None: ...

    def residual(self, z: np.ndarray, w: np.ndarray) -> np.ndarray: ...
    def jacobians(self, z: np.ndarray, w: np.ndarray) -> tuple: ...
    def value(self, z: np.ndarray, w: np.ndarray): ...
    def gradient(self, z: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...
    def hessian(self, z: np.ndarray | None = None, w: np.ndarray | None = None): ...
    def term_quadratic(self, name: str, z: np.ndarray, w: np.ndarray) -> np.ndarray: ...
    def mode(self, w: np.ndarray, z0: np.ndarray, tol: float, max_iter: int) -> np.ndarray: ...
    def gradient_parts(self, w: np.ndarray) -> tuple: ...


class FreeEnergy:
    """F(beliefs, data) of a factor graph; numbers in, numbers out, batch axis optional."""

    #: "auto" compiles dense up to this many packed latent entries, sparse above: where a
    #: one-off declare + compile + mode + marginals costs about the same on both, warm in one
    #: process (`fgai bench scale`'s backend rows) and cold in fresh processes (after the
    #: dense path's second pass: a 4-D chain at 160 entries dense 3.98 ms, sparse 4.19; at 180
    #: 6.01 and 4.35; a 12-D state at 168: 4.63 and 4.62), docs/large-graphs.md
    DENSE_LIMIT = 168
    #: the same limit for a graph with nonlinear means: dense Gauss-Newton re-forms and solves
    #: the nz x nz Hessian every iteration; on a pendulum chain dense 10.1 ms vs sparse 11.4 at
    #: 80 entries, 15.2 vs 13.7 at 90 (the same backend rows)
    NONLINEAR_DENSE_LIMIT = 80
    #: the full covariance (and joint_covariance's work space) is refused above this many bytes
    FULL_COVARIANCE_LIMIT = 2.0 * 1024**3

    def __init__(self, graph, backend: str = "auto"):
        if backend not in BACKENDS:
            raise BackendError(f"compile(backend={backend!r}): choose one of {', '.join(BACKENDS)}")
        with collector_paused():
            self._compile(graph, backend)

    def _compile(self, graph, backend: str) -> None:
        self.graph = graph
        self.layout = layout = Layout(graph)
        if backend == "auto":
            affine = all(map(_IS_AFFINE, graph.factors))  # read from C: 10^4 factors node by node
            limit = self.DENSE_LIMIT if affine else self.NONLINEAR_DENSE_LIMIT
            backend = "dense" if layout.nz <= limit else "sparse"
        self.backend = backend
        self.engine: DenseBackend | SparseBackend = (
            DenseBackend(graph, layout) if backend == "dense" else SparseBackend(graph, layout)
        )
        self._factor_count = len(graph.factors)  # the factors compiled (a graph only appends)
        self.is_affine = self.engine.is_affine
        self.log_norm = self.engine.log_norm
        self.undetermined = self.engine.undetermined

    @cached_property
    def terms(self) -> list:
        """(factor, slice of its rows) of every compiled factor, formed when first read (printing,
        the GTSAM bridge): 10^4 tuples kept from compile would each be walked by every later
        garbage collection."""
        rows = self.engine.rows
        return [(factor, rows[factor.name]) for factor in self.graph.factors[: self._factor_count]]

    @property
    def m(self) -> int:
        """Rows of the stacked residual."""
        if isinstance(self.engine, SparseBackend):
            return self.engine.assembly.m
        return sum(sl.stop - sl.start for _, sl in self.terms)

    @property
    def is_sparse(self) -> bool:
        return self.backend == "sparse"

    @cached_property
    def assembly(self) -> Assembly:
        """The sparse assembly (A, B, c, W as scipy.sparse) of the stacked residual; the GTSAM
        bridge reads it. The sparse backend has it already; the dense one builds it on request."""
        if isinstance(self.engine, SparseBackend):
            return self.engine.assembly
        return assemble(self.graph, self.layout)

    @property
    def maps(self) -> AffineMaps:
        """The precomposed maps of a dense affine graph: ``gradient_maps``, ``whitened_maps`` and
        ``term_rows``, what a controller folds into its tick (see _maps.AffineMaps)."""
        if self.engine.maps is None:
            if not self.is_affine:
                raise DataError(
                    f"graph '{self.graph.name}' has nonlinear means, so its gradient and steps are "
                    "not fixed maps; use descend() or mode(), which relinearise"
                )
            raise BackendError(
                f"the precomposed maps (descent_step, conditional_mode, mode(fixed=...), gradient_maps, "
                f"whitened_maps) are dense, and graph '{self.graph.name}' was compiled with the sparse "
                f"backend ({self.layout.nz} latent entries). Use descend(), gradient() and mode(), or "
                "compile(backend='dense') if the graph is small enough"
            )
        return self.engine.maps

    # -- packing -------------------------------------------------------------------------------
    def pack_beliefs(self, beliefs: dict) -> tuple[np.ndarray, int | None]:
        return self.layout.pack(beliefs, "beliefs")

    def pack_data(self, data: dict) -> tuple[np.ndarray, int | None]:
        return self.layout.pack(data, "data")

    def _pack(self, beliefs: dict, data: dict) -> tuple[np.ndarray, np.ndarray]:
        z, bz = self.pack_beliefs(beliefs)
        w, bw = self.pack_data(data)
        if bz is not None and bw is not None and bz != bw:
            raise DataError(
                f"beliefs have batch size {bz} but data have {bw}; use the same B, or no batch axis"
            )
        return z, w

    # -- residuals and Jacobians ---------------------------------------------------------------
    def residual(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The stacked residual r [..., m] of packed beliefs and inputs (not whitened)."""
        return self.engine.residual(z, w)

    def jacobians(self, z: np.ndarray, w: np.ndarray) -> tuple:
        """dr/dz [..., m, nz] and dr/dw [..., m, nw]; constant matrices for affine graphs.

        On the sparse backend: sparse matrices at one point (z [nz], w [nw])."""
        return self.engine.jacobians(z, w)

    def term_rows(self, name: str) -> slice:
        """The rows of the stacked residual that belong to factor ``name``, on either backend
        (a graph with nonlinear means has them too; ``maps.term_rows`` is the same for the maps)."""
        if name not in self.engine.rows:
            raise DataError(
                f"graph '{self.graph.name}' has no factor '{name}'; factors: {list(self.engine.rows)}"
            )
        return self.engine.rows[name]

    def term_quadratic(self, name: str, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        """r' Pi r of one factor on packed arrays, e.g. the sensory prediction error eps' Pi eps."""
        self.term_rows(name)  # a named error for an unknown factor
        return self.engine.term_quadratic(name, z, w)

    # -- the free energy and its derivatives ---------------------------------------------------
    def value(self, beliefs: dict, data: dict) -> float | np.ndarray:
        """F = sum over factors of 1/2 r' Pi r + 1/2 ln|Sigma|; a float, or [B] for batches."""
        z, w = self._pack(beliefs, data)
        with np.errstate(over="ignore", invalid="ignore"):
            f = self.engine.value(z, w)
        if not np.all(np.isfinite(f)):
            raise DataError(_overflow(self.graph.name, "F"))
        return float(f) if np.ndim(f) == 0 else f

    def gradient(self, beliefs: dict, data: dict, wrt=None) -> dict:
        """dF/d(name) for each latent (default) or each name in ``wrt`` (latents or inputs)."""
        z, w = self._pack(beliefs, data)
        names = self.layout.latent_names if wrt is None else list(wrt)
        for name in names:
            self.graph.node(name)
        with np.errstate(over="ignore", invalid="ignore"):
            gz, gw = self.engine.gradient(z, w)
        if not (np.all(np.isfinite(gz)) and np.all(np.isfinite(gw))):
            raise DataError(_overflow(self.graph.name, "dF"))
        out = {}
        for name in names:
            if name in self.layout.z_slices:
                out[name] = gz[..., self.layout.z_slices[name]]
            else:
                out[name] = gw[..., self.layout.w_slices[name]]
        return out

    def hessian(self, beliefs: dict | None = None, data: dict | None = None):
        """d2F/dz2 over the packed latents (see ``layout``); Gauss-Newton J' Pi J where nonlinear.

        On the sparse backend it is a scipy.sparse CSC matrix."""
        if self.is_affine:
            return self.engine.hessian()
        if beliefs is None or data is None:
            raise DataError("a nonlinear graph's Hessian depends on the point: pass beliefs and data")
        z, w = self._pack(beliefs, data)
        return self.engine.hessian(z, w)

    # -- inference -------------------------------------------------------------------------------
    def mode(
        self,
        data: dict,
        init: dict | None = None,
        tol: float = 1e-12,
        max_iter: int = 100,
        fixed: dict | None = None,
    ) -> dict:
        """The exact minimiser over the latents: closed form if affine, Gauss-Newton otherwise.

        ``fixed`` holds some latents at given values and minimises over the others
        (affine graphs), e.g. the action's mode given the state belief.
        """
        _check_iterations(max_iter, tol)
        if fixed:
            return self._conditional_mode_dict(data, fixed)
        check_determined(self)
        w, _ = self.pack_data(data)
        z0 = np.zeros(self.layout.nz) if init is None else self.pack_beliefs(init)[0]
        with np.errstate(over="ignore", invalid="ignore"):
            z = self.engine.mode(w, z0, tol, max_iter)
        if not np.all(np.isfinite(z)):
            raise DataError(_overflow(self.graph.name, "the mode"))
        return self.layout.unpack(z)

    def _conditional_mode_dict(self, data, fixed):
        free = [n for n in self.layout.latent_names if n not in fixed]
        step = self.conditional_mode(free)
        w, _ = self.pack_data(data)
        filled = dict(fixed)
        for name in free:
            filled[name] = np.zeros(self.graph.node(name).size)
        z, _ = self._pack(filled, data)
        return self.layout.unpack(step(z, w))

    def covariance(
        self, data: dict | None = None, joint: bool = False, beliefs: dict | None = None
    ) -> dict | np.ndarray:
        """Laplace covariance, the inverse Hessian: per-latent marginal blocks, or the joint matrix.

        A latent's block is [size, size]; a family's is [count, size, size], each member's
        marginal. For a nonlinear graph it is taken at ``beliefs`` (default: the mode for
        ``data``). On the sparse backend the blocks come from selected inversion, and the
        joint matrix is refused above FULL_COVARIANCE_LIMIT bytes.
        """
        check_determined(self)
        z, w = self._point(data, beliefs)
        if isinstance(self.engine, SparseBackend):
            if not joint:
                return self.engine.marginals(z, w)
            check_full_size(self.graph.name, self.layout.nz, self.FULL_COVARIANCE_LIMIT)
            return self.engine.joint(np.arange(self.layout.nz), z, w)
        cov = self.engine.covariance(z, w)
        if joint:
            return cov.copy()
        out = {}
        for node in self.layout.latents:
            block = cov[..., self.layout.z_slices[node.name], self.layout.z_slices[node.name]]
            out[node.name] = _member_blocks(block, node) if node.is_family else block.copy()
        return out

    def _point(self, data, beliefs) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Packed (z, w) where a nonlinear graph's covariance is taken; (None, None) if affine."""
        if self.is_affine:
            return None, None
        if data is None:
            raise DataError("a nonlinear graph's covariance depends on the data: pass data")
        if beliefs is None:
            beliefs = self.mode(data)
        return self._pack(beliefs, data)

    def joint_covariance(self, names, data: dict | None = None, beliefs: dict | None = None) -> np.ndarray:
        """The joint marginal covariance of the named latents (or members, "x[3]"), like GTSAM's
        jointMarginalCovariance: one matrix over their packed entries, in the order given.

        On the sparse backend it solves for the entries' columns, an nz x k work space that is
        refused above FULL_COVARIANCE_LIMIT bytes like the full covariance."""
        check_determined(self)
        entries = np.concatenate([self._entries(name) for name in names]) if names else np.zeros(0, int)
        z, w = self._point(data, beliefs)
        if isinstance(self.engine, SparseBackend):
            _check_work_space(self.graph.name, self.layout.nz, entries.size, self.FULL_COVARIANCE_LIMIT)
            return self.engine.joint(entries, z, w)
        return self.engine.covariance(z, w)[..., entries[:, None], entries[None, :]].copy()

    def _entries(self, name: str) -> np.ndarray:
        """Packed entries of a latent "x" or of one family member "x[3]"."""
        base, _, member = name.partition("[")
        if base not in self.layout.z_slices:
            raise DataError(
                f"graph '{self.graph.name}' has no latent '{base}'; latents: {self.layout.latent_names}"
            )
        sl = self.layout.z_slices[base]
        if not member:
            return np.arange(sl.start, sl.stop)
        node = self.layout.nodes[base]
        digits = member.rstrip("]")
        t = int(digits) if digits.isdigit() else -1
        if not node.is_family or not 0 <= t < node.count:
            raise DataError(f"'{name}' is not a member of a latent family of graph '{self.graph.name}'")
        return sl.start + t * node.size + np.arange(node.size)

    def descend(self, beliefs: dict, data: dict, rate, dt: float, steps: int = 1) -> dict:
        """The paper's gradient flow: mu <- mu + dt (D mu - rate dF/dmu), ``steps`` times."""
        z, w = self._pack(beliefs, data)
        return self.layout.unpack(descend(self.engine, z, w, rate, dt, steps))

    def descent_step(self, rate, dt: float, terms=None) -> AffineStep:
        """One precomposed descent step on packed arrays, z <- z @ MT + w @ NT + n0 (affine graphs).

        ``terms`` descends the gradient of the named factors only (default: all of F).
        """
        return descent_step(self.maps, self.layout, rate, dt, terms)

    def conditional_mode(self, free, terms=None) -> AffineStep:
        """The step that sets the ``free`` latents to their exact mode given the rest (affine graphs),
        of all the factors or of those named in ``terms``."""
        return conditional_mode(self.maps, self.layout, list(free), terms)

    # -- printing --------------------------------------------------------------------------------
    def __str__(self):
        lay = self.layout
        lat = ", ".join(
            f"{n.name}[{_count_prefix(n)}{n.dim}{'x' + str(n.orders) + ' orders' if n.orders > 1 else ''}]"
            for n in lay.latents
        )
        inp = ", ".join(f"{n.name}[{_count_prefix(n)}{n.dim}] ({n.kind})" for n in lay.inputs)
        kind = "affine" if self.is_affine else "nonlinear"
        lines = [
            f"FreeEnergy '{self.graph.name}' ({kind}, {len(self.terms)} terms); latents: {lat}; "
            f"inputs: {inp or 'none'}"
        ]
        width = max((len(f.name) for f, _ in self.terms), default=0)
        for factor, _ in self.terms:
            eps = _paren(factor.target, factor.mean)
            term = f"1/2 {eps}' Pi {eps} + 1/2 ln|Sigma|"
            many = "" if factor.count is None else f"  x {factor.count} members"
            lines.append(f"  {factor.name:<{width}}  {term}   [{factor.noise.describe()}]{many}")
            for _, part in factor.mean.nonlinear:
                how = "finite differences" if part.jacobian is None else "user-supplied"
                lines.append(f"  {'':<{width}}  Jacobian of {part.label}: {how}")
        return "\n".join(lines)

    def __repr__(self):
        return f"<FreeEnergy '{self.graph.name}': {len(self.terms)} terms>"


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector paused while compiling, its state restored after.

    Compiling a graph declared node by node allocates tens of thousands of small arrays, and
    each collection they trigger walks every object the graph holds (at 1e4 steps, building
    the Layout alone took 25 or 105 ms by whether a full collection fell inside it). The few
    cycles compile makes (a dense backend and its maps) are collected by the next collection
    after it, so nothing is lost, only deferred."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _overflow(graph: str, what: str) -> str:
    return (
        f"graph '{graph}': {what} overflowed to inf at these beliefs and data (some entries are near "
        "1e308); rescale the units so the numbers stay far from the float64 limit"
    )


def _paren(target, mean) -> str:
    """The residual in paper notation, e.g. (y - x) or (u - 2*(goal - x))."""
    if mean.label == "0":
        return f"({target.label})"
    return f"({target.label} - {mean._wrapped_label()})"


def _count_prefix(node) -> str:
    return f"{node.count} x " if node.is_family else ""


def _member_blocks(block: np.ndarray, node) -> np.ndarray:
    """[..., count, size, size] diagonal blocks of a family's [count*size, count*size] covariance."""
    n, k = node.count, node.size
    full = block.reshape(block.shape[:-2] + (n, k, n, k))
    idx = np.arange(n)
    return np.moveaxis(full[..., idx, :, idx, :], 0, -3).copy()


def _check_iterations(max_iter, tol) -> None:
    if not isinstance(max_iter, (int, np.integer)) or isinstance(max_iter, bool) or max_iter < 1:
        raise DataError(f"mode(max_iter={max_iter!r}): give a whole number of iterations, 1 or more")
    if not isinstance(tol, (int, float, np.floating)) or isinstance(tol, bool) or not tol >= 0:
        raise DataError(f"mode(tol={tol!r}): give a non-negative tolerance")


def _check_work_space(graph_name: str, nz: int, k: int, limit_bytes: float) -> None:
    """joint_covariance solves for k columns of an nz x nz inverse: 8 nz k bytes of work space."""
    need = 8.0 * nz * k
    if need > limit_bytes:
        raise CovarianceTooLargeError(
            f"joint_covariance of {k} entries of graph '{graph_name}' solves for {k} columns of the "
            f"{nz} x {nz} inverse Hessian, {byte_size(need)} of float64, above the limit of "
            f"{byte_size(limit_bytes)} (FreeEnergy.FULL_COVARIANCE_LIMIT). Ask for fewer latents at "
            "once, or for each latent's marginal with fe.covariance(data)"
        )
