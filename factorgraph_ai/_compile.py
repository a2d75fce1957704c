"""The compiled free energy: every factor stacked into fixed matrices.

With r = A z + B w + c (all factors' residuals stacked) and P the block-diagonal
precision, F = 1/2 r' P r + 1/2 sum ln|Sigma|. For an affine graph A, B, c are
constant, so the gradient, the Hessian and the exact mode are fixed affine maps of
(z, w), built once here. Nonlinear parts add C fn(inputs) to r and are linearised
where needed (Gauss-Newton).

Two backends share one sparse assembly (see _assemble). "dense" keeps today's
precomposed dense maps, the fastest for the controller's tick on a few dozen latents.
"sparse" keeps the whitened maps sparse and factors H = J'PJ once (LDL' with AMD, see
_determinacy); nothing it stores grows with the square of the graph. "auto" picks dense
up to DENSE_LIMIT packed latent entries (NONLINEAR_DENSE_LIMIT with nonlinear means),
sparse above.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._assemble import assemble, dense_precision
from ._descent import AffineStep, conditional_mode, descend, descent_step
from ._determinacy import check_determined, factorise, undetermined_labels
from ._errors import BackendError, DataError
from ._layout import Layout
from ._nonlinear import SparseNonlinear, call_part, dense_gauss_newton, input_jacobians, shaped_inputs
from ._sparse import SparseAffine, apply, check_full_size, gauss_newton_hessian, joint_block, marginals

BACKENDS = ("auto", "dense", "sparse")


@dataclass
class _NonlinearTerm:
    rows: np.ndarray  # C placed in the stacked residual: [m, members*out]
    part: object  # NonlinearPart or FamilyNonlinearPart
    inputs: list  # (Ez [members*d, nz], Ew [members*d, nw], e [members*d]) per input
    count: int | None = None  # members of a family part (fn sees [..., count, d])


@dataclass(frozen=True)
class GradientMaps:
    """dF/dz = z @ zz.T + w @ zw.T + z0 and dF/dw = z @ wz.T + w @ ww.T + w0 (affine graphs)."""

    zz: np.ndarray
    zw: np.ndarray
    z0: np.ndarray
    wz: np.ndarray
    ww: np.ndarray
    w0: np.ndarray


class FreeEnergy:
    """F(beliefs, data) of a factor graph; numbers in, numbers out, batch axis optional."""

    #: "auto" compiles dense up to this many packed latent entries: the dense maps are
    #: nz x nz, and below it the precomposed products beat sparse ones (docs/large-graphs.md)
    DENSE_LIMIT = 400
    #: the same limit for a graph with nonlinear means: dense Gauss-Newton re-forms and solves
    #: the nz x nz Hessian every iteration, and sparse overtook it between 80 and 160 entries
    #: on a pendulum chain (3x faster at 160, 60x at 400: `fgai bench nonlinear`)
    NONLINEAR_DENSE_LIMIT = 100
    #: the full covariance on the sparse backend is refused above this many bytes
    FULL_COVARIANCE_LIMIT = 2.0 * 1024**3

    def __init__(self, graph, backend: str = "auto"):
        if backend not in BACKENDS:
            raise BackendError(f"compile(backend={backend!r}): choose one of {', '.join(BACKENDS)}")
        self.graph = graph
        self.layout = layout = Layout(graph)
        self.assembly = asm = assemble(graph, layout)
        self.terms = [(factor, asm.rows[factor.name]) for factor in graph.factors]
        self.m = asm.m
        self.log_norm = asm.log_norm
        self.is_affine = not asm.nonlinear
        if backend == "auto":
            limit = self.DENSE_LIMIT if self.is_affine else self.NONLINEAR_DENSE_LIMIT
            backend = "dense" if layout.nz <= limit else "sparse"
        self.backend = backend
        if backend == "dense":
            self._init_dense(asm)
        else:
            self._init_sparse(asm)

    def _init_dense(self, asm) -> None:
        self.A, self.B, self.c = asm.A.toarray(), asm.B.toarray(), asm.c.copy()
        self.P = dense_precision(self.graph)
        # contiguous transposes: z @ A.T on a transposed view is several times slower per tick
        self._AT, self._BT = np.ascontiguousarray(self.A.T), np.ascontiguousarray(self.B.T)
        self._term_cache: dict = {}
        self.nonlinear = [_dense_term(t) for t in asm.nonlinear]
        if self.is_affine:
            _, free = factorise(gauss_newton_hessian((asm.W @ asm.A).tocsr(), self.layout))
        else:
            free = self._untouched_entries()
        self.undetermined = undetermined_labels(self.layout, free)
        if self.is_affine:
            self.maps = self._maps_of_rows(np.arange(self.m))
            self.H = self.maps.zz
            if not self.undetermined:
                self.H_inv = np.linalg.inv(self.H)
                self.H_inv = 0.5 * (self.H_inv + self.H_inv.T)
                # mode(w) = w @ mode_w.T + mode_0: fixed once here
                self.mode_w = -self.H_inv @ self.maps.zw
                self.mode_0 = -self.H_inv @ self.maps.z0

    def _init_sparse(self, asm) -> None:
        self.nonlinear = asm.nonlinear
        self._sparse: Any
        if self.is_affine:
            self._sparse = SparseAffine(asm, self.layout)
            self._factorisation, free = factorise(self._sparse.hessian)
        else:
            self._sparse = SparseNonlinear(asm, self.layout)
            free = self._untouched_entries()
        self.undetermined = undetermined_labels(self.layout, free)

    def _untouched_entries(self) -> np.ndarray:
        """Latent entries that no factor's residual (affine or nonlinear input) uses."""
        used = self.assembly.A.getnnz(axis=0) > 0
        for term in self.assembly.nonlinear:
            for ez, _, _, _ in term.inputs:
                used |= ez.getnnz(axis=0) > 0
        return np.flatnonzero(~used)

    @property
    def is_sparse(self) -> bool:
        return self.backend == "sparse"

    def _dense_only(self, what: str) -> None:
        if self.is_sparse:
            raise BackendError(
                f"{what} builds dense precomposed maps, and graph '{self.graph.name}' was compiled "
                f"with the sparse backend ({self.layout.nz} latent entries). Use descend(), gradient() "
                "and mode(), or compile(backend='dense') if the graph is small enough"
            )

    # -- packing -------------------------------------------------------------------------------
    def pack_beliefs(self, beliefs: dict) -> tuple[np.ndarray, int | None]:
        return self.layout.pack(beliefs, "beliefs")

    def pack_data(self, data: dict) -> tuple[np.ndarray, int | None]:
        return self.layout.pack(data, "data")

    def _pack(self, beliefs, data):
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
        if self.is_sparse:
            asm = self.assembly
            if self.is_affine:
                return apply(asm.A, z) + apply(asm.B, w) + asm.c
            return self._sparse.residual(z, w)
        r = z @ self._AT + w @ self._BT + self.c
        for term in self.nonlinear:
            out = call_part(term.part, term.count, self._inputs(term, z, w))
            r = r + out @ term.rows.T
        return r

    @staticmethod
    def _inputs(term, z, w):
        return [z @ ez.T + w @ ew.T + e for ez, ew, e in term.inputs]

    def jacobians(self, z: np.ndarray, w: np.ndarray) -> tuple:
        """dr/dz [..., m, nz] and dr/dw [..., m, nw]; constant matrices for affine graphs.

        On the sparse backend: sparse matrices at one point (z [nz], w [nw])."""
        if self.is_sparse:
            if self.is_affine:
                return self.assembly.A, self.assembly.B
            return self._sparse.jacobian(z, w), self._sparse.input_jacobian(z, w)
        if self.is_affine:
            return self.A, self.B
        batch = np.broadcast_shapes(z.shape[:-1], w.shape[:-1])
        jz = np.broadcast_to(self.A, batch + self.A.shape).copy()
        jw = np.broadcast_to(self.B, batch + self.B.shape).copy()
        for term in self.nonlinear:
            inputs = self._inputs(term, z, w)
            jacs = input_jacobians(term.part, shaped_inputs(term.count, inputs))
            for (ez, ew, _), jac in zip(term.inputs, jacs):
                jr = term.rows @ _dense_block_diagonal(jac, term.count)  # [..., m, d]
                jz = jz + jr @ ez
                jw = jw + jr @ ew
        return jz, jw

    def term_quadratic(self, name: str, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        """r' Pi r of one factor on packed arrays, e.g. the sensory prediction error eps' Pi eps."""
        if self.is_sparse:
            sl = self.term_rows(name)
            whitened = apply(self.assembly.W[sl][:, sl], self.residual(z, w)[..., sl])
            return np.sum(whitened * whitened, axis=-1)
        if self.is_affine:
            wz, ww, wc = self.whitened_maps(name)
            rw = z @ wz + w @ ww + wc
            return np.sum(rw * rw, axis=-1)
        sl = self.term_rows(name)
        r = self.residual(z, w)[..., sl]
        return np.sum((r @ self.P[sl, sl]) * r, axis=-1)

    def term_rows(self, name: str) -> slice:
        """The rows of the stacked residual that belong to factor ``name`` (its term of F)."""
        if name in self.assembly.rows:
            return self.assembly.rows[name]
        raise DataError(
            f"graph '{self.graph.name}' has no factor '{name}'; factors: {[f.name for f, _ in self.terms]}"
        )

    # -- the free energy and its derivatives ---------------------------------------------------
    def value(self, beliefs: dict, data: dict) -> float | np.ndarray:
        """F = sum over factors of 1/2 r' Pi r + 1/2 ln|Sigma|; a float, or [B] for batches."""
        z, w = self._pack(beliefs, data)
        with np.errstate(over="ignore", invalid="ignore"):
            f = self._value(z, w)
        if not np.all(np.isfinite(f)):
            raise DataError(_overflow(self.graph.name, "F"))
        return f

    def _value(self, z, w):
        if self.is_sparse:
            f = self._sparse.value(z, w)
            return float(f) if np.ndim(f) == 0 else f
        if self.is_affine:  # whitened once: r' P r = |z A'L + w B'L + c L|^2 with P = L L'
            wz, ww, wc = self.whitened_maps(None)
            rw = z @ wz + w @ ww + wc
            f = 0.5 * np.sum(rw * rw, axis=-1) + self.log_norm
        else:
            r = self.residual(z, w)
            f = 0.5 * np.sum((r @ self.P) * r, axis=-1) + self.log_norm
        return float(f) if np.ndim(f) == 0 else f

    def whitened_maps(self, name: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The whitened residual maps ``(A'L, B'L, cL)`` of all terms (``name=None``) or of one factor.

        With P = L L' (Cholesky of the precision), the whitened residual of packed beliefs ``z``
        [.., nz] and inputs ``w`` [.., nw] is ``rw = z @ A'L + w @ B'L + cL``, and
        F = 1/2 |rw|^2 + log_norm. Controllers read F and each factor's prediction error from
        one product per tick. Cached; affine graphs on the dense backend only."""
        self._dense_only("whitened_maps")
        if name not in self._term_cache:
            sl = slice(None) if name is None else self.term_rows(name)
            chol = np.linalg.cholesky(self.P[sl, sl])
            self._term_cache[name] = (
                np.ascontiguousarray(self.A[sl].T @ chol),
                np.ascontiguousarray(self.B[sl].T @ chol),
                self.c[sl] @ chol,
            )
        return self._term_cache[name]

    def gradient(self, beliefs: dict, data: dict, wrt=None) -> dict:
        """dF/d(name) for each latent (default) or each name in ``wrt`` (latents or inputs)."""
        z, w = self._pack(beliefs, data)
        names = self.layout.latent_names if wrt is None else list(wrt)
        for name in names:
            self.graph.node(name)
        with np.errstate(over="ignore", invalid="ignore"):
            gz, gw = self._gradient(z, w)
        if not (np.all(np.isfinite(gz)) and np.all(np.isfinite(gw))):
            raise DataError(_overflow(self.graph.name, "dF"))
        out = {}
        for name in names:
            if name in self.layout.z_slices:
                out[name] = gz[..., self.layout.z_slices[name]]
            else:
                out[name] = gw[..., self.layout.w_slices[name]]
        return out

    def _gradient(self, z, w):
        if self.is_sparse:
            return self._sparse.gradient(z, w)
        r = self.residual(z, w)
        e = r @ self.P
        jz, jw = self.jacobians(z, w)
        if self.is_affine:
            return e @ jz, e @ jw
        return np.einsum("...m,...mn->...n", e, jz), np.einsum("...m,...mn->...n", e, jw)

    def hessian(self, beliefs: dict | None = None, data: dict | None = None) -> np.ndarray:
        """d2F/dz2 over the packed latents (see ``layout``); Gauss-Newton J' Pi J where nonlinear.

        On the sparse backend it is a scipy.sparse CSC matrix."""
        if self.is_affine:
            return self._sparse.hessian.copy() if self.is_sparse else self.H.copy()
        if beliefs is None or data is None:
            raise DataError("a nonlinear graph's Hessian depends on the point: pass beliefs and data")
        z, w = self._pack(beliefs, data)
        if self.is_sparse:
            return self._sparse.hessian(z, w)
        return self._gn_hessian(z, w)

    def _gn_hessian(self, z, w):
        jz, _ = self.jacobians(z, w)
        return np.swapaxes(jz, -1, -2) @ self.P @ jz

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
        if fixed:
            self._dense_only("mode(fixed=...)")
            return self._conditional_mode_dict(data, fixed)
        check_determined(self)
        w, _ = self.pack_data(data)
        if self.is_affine and self.is_sparse:
            return self.layout.unpack(self._sparse.mode(self._factorisation, w))
        if self.is_affine:
            return self.layout.unpack(w @ self.mode_w.T + self.mode_0)
        z0 = np.zeros(self.layout.nz) if init is None else self.pack_beliefs(init)[0]
        if self.is_sparse:
            return self.layout.unpack(self._sparse_gauss_newton(z0, w, tol, max_iter))
        return self.layout.unpack(self._gauss_newton(z0, w, tol, max_iter))

    def _sparse_gauss_newton(self, z0, w, tol, max_iter):
        shape = np.broadcast_shapes(z0.shape[:-1], w.shape[:-1])
        zb = np.broadcast_to(z0, shape + (self.layout.nz,)).reshape(-1, self.layout.nz)
        wb = np.broadcast_to(w, shape + (self.layout.nw,)).reshape(-1, self.layout.nw)
        name = self.graph.name
        rows = [self._sparse.gauss_newton(a.copy(), b, tol, max_iter, name) for a, b in zip(zb, wb)]
        return np.stack(rows).reshape(shape + (self.layout.nz,))

    def _conditional_mode_dict(self, data, fixed):
        free = [n for n in self.layout.latent_names if n not in fixed]
        step = self.conditional_mode(free)
        w, bw = self.pack_data(data)
        filled = dict(fixed)
        for name in free:
            filled[name] = np.zeros(self.graph.node(name).size)
        z, _ = self._pack(filled, data)
        return self.layout.unpack(step(z, w))

    def _gauss_newton(self, z, w, tol, max_iter):
        z = np.broadcast_to(z, np.broadcast_shapes(z.shape[:-1], w.shape[:-1]) + (self.layout.nz,)).copy()
        return dense_gauss_newton(self, z, w, tol, max_iter)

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
        if self.is_sparse:
            return self._sparse_covariance(data, joint, beliefs)
        cov = self._dense_covariance(data, beliefs)
        if joint:
            return cov.copy()
        out = {}
        for node in self.layout.latents:
            block = cov[..., self.layout.z_slices[node.name], self.layout.z_slices[node.name]]
            out[node.name] = _member_blocks(block, node) if node.is_family else block.copy()
        return out

    def _dense_covariance(self, data, beliefs) -> np.ndarray:
        if self.is_affine:
            return self.H_inv
        z, w = self._point(data, beliefs)
        return np.linalg.inv(self._gn_hessian(z, w))

    def _point(self, data, beliefs):
        if data is None:
            raise DataError("a nonlinear graph's covariance depends on the data: pass data")
        if beliefs is None:
            beliefs = self.mode(data)
        return self._pack(beliefs, data)

    def _sparse_factorisation(self, data, beliefs):
        if self.is_affine:
            return self._factorisation
        z, w = self._point(data, beliefs)
        if z.ndim > 1 or w.ndim > 1:
            raise DataError("the sparse backend's nonlinear covariance takes one data row, not a batch")
        return self._sparse.factorisation(z, w, self.graph.name)

    def _sparse_covariance(self, data, joint, beliefs):
        factor = self._sparse_factorisation(data, beliefs)
        if joint:
            check_full_size(self.graph.name, self.layout.nz, self.FULL_COVARIANCE_LIMIT)
            return joint_block(factor, np.arange(self.layout.nz))
        return marginals(factor, self.layout)

    def joint_covariance(self, names, data: dict | None = None, beliefs: dict | None = None) -> np.ndarray:
        """The joint marginal covariance of the named latents (or members, "x[3]"), like GTSAM's
        jointMarginalCovariance: one matrix over their packed entries, in the order given."""
        check_determined(self)
        entries = np.concatenate([self._entries(name) for name in names])
        if self.is_sparse:
            return joint_block(self._sparse_factorisation(data, beliefs), entries)
        return self._dense_covariance(data, beliefs)[np.ix_(entries, entries)].copy()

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
        return self.layout.unpack(descend(self, z, w, rate, dt, steps))

    def gradient_step_parts(self, w: np.ndarray):
        """(H, g0) with dF/dz = H z + g0 on the sparse backend (affine graphs): descend's mat-vecs."""
        sparse = self._sparse
        return sparse.hessian, apply(sparse.AwT, apply(sparse.Bw, w) + sparse.cw)

    def descent_step(self, rate, dt: float, terms=None) -> AffineStep:
        """One precomposed descent step on packed arrays, z <- z @ MT + w @ NT + n0 (affine graphs).

        ``terms`` descends the gradient of the named factors only (default: all of F).
        """
        self._dense_only("descent_step")
        return descent_step(self, rate, dt, terms)

    def conditional_mode(self, free) -> AffineStep:
        """The step that sets the ``free`` latents to their exact mode given the rest (affine graphs)."""
        self._dense_only("conditional_mode")
        return conditional_mode(self, list(free))

    def gradient_maps(self, terms=None) -> GradientMaps:
        """The affine maps of the gradient, for controllers that fold them into one tick.

        ``terms`` restricts them to the named factors' terms (default: all of F).
        """
        if not self.is_affine:
            raise DataError(f"graph '{self.graph.name}' has nonlinear means; its gradient is not a fixed map")
        self._dense_only("gradient_maps")
        if terms is None:
            return self.maps
        return self._maps_of_rows(np.concatenate([np.arange(self.m)[self.term_rows(t)] for t in terms]))

    def _maps_of_rows(self, rows) -> GradientMaps:
        a, b, c = self.A[rows], self.B[rows], self.c[rows]
        p = self.P[np.ix_(rows, rows)]  # block diagonal: whole factors keep their own block
        ap, bp = a.T @ p, b.T @ p
        return GradientMaps(ap @ a, ap @ b, ap @ c, bp @ a, bp @ b, bp @ c)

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


def _dense_term(term) -> _NonlinearTerm:
    inputs = [(ez.toarray(), ew.toarray(), e) for ez, ew, e, _ in term.inputs]
    return _NonlinearTerm(term.place.toarray(), term.part, inputs, term.count)


def _dense_block_diagonal(jac: np.ndarray, count) -> np.ndarray:
    """[..., count, out, d] member Jacobians as [..., count*out, count*d] (dense: small graphs)."""
    if count is None:
        return jac
    out, d = jac.shape[-2:]
    full = np.zeros(jac.shape[:-3] + (count, out, count, d))
    idx = np.arange(count)
    full[..., idx, :, idx, :] = np.moveaxis(jac, -3, 0)
    return full.reshape(jac.shape[:-3] + (count * out, count * d))
