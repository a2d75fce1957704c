"""Nonlinear means: evaluating them, their Jacobians, and Gauss-Newton on the sparse backend.

A nonlinear part adds ``place @ fn(inputs)`` to the stacked residual. Over a family, fn is
called once on [count, d] arrays; its Jacobian [count, out, d] is block diagonal in the
flattened inputs, so the sparse Jacobian is assembled factor by factor from those blocks.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ._determinacy import factorise, refactorise
from ._errors import ConvergenceError, DataError, DimensionError, IndeterminateError
from ._sparse import apply, gauss_newton_hessian
from .values import float_array


def _batch_shape(inputs: list, count) -> tuple:
    """The batch axes the function is called with (inputs are [..., d] or [..., count, d])."""
    trail = 1 if count is None else 2
    return np.broadcast_shapes(*[np.shape(x)[:-trail] for x in inputs])


def checked_output(part, value, inputs: list, count=None) -> np.ndarray:
    """The user's fn(*inputs) as floats of exactly the expected shape, and finite; else an error
    naming the Nonlinear (never silent broadcasting of a function that ignores the batch axis)."""
    out = float_array(value, f"the output of Nonlinear {part.label}")
    batch = _batch_shape(inputs, count)
    want = batch + ((part.dim,) if count is None else (count, part.dim))
    if out.shape != want:
        got = ", ".join(str(np.shape(x)) for x in inputs)
        raise DimensionError(
            f"Nonlinear {part.label} returned shape {out.shape} for inputs of shape {got}; it must "
            f"return {want} (keep the leading batch axes, e.g. index with x[..., 0])"
        )
    if not np.isfinite(out).all():
        raise DataError(f"Nonlinear {part.label} returned NaN or inf; check its domain at these inputs")
    return out


def call_part(part, count, inputs: list) -> np.ndarray:
    """fn on flattened inputs [..., members*d]; returns [..., members*out]."""
    if count is None:
        return checked_output(part, part.fn(*inputs), inputs)
    shaped = shaped_inputs(count, inputs)
    out = checked_output(part, part.fn(*shaped), shaped, count)
    return out.reshape(out.shape[:-2] + (count * part.dim,))


def _checked_jacobians(part, jac, inputs: list) -> list:
    """The user's Jacobians, one [..., out, d_k] per input, checked for count, shape and finiteness."""
    jacs = [jac] if len(inputs) == 1 and not isinstance(jac, (list, tuple)) else list(jac)
    if len(jacs) != len(inputs):
        raise DimensionError(
            f"the jacobian of Nonlinear {part.label} returned {len(jacs)} matrices for {len(inputs)} inputs; "
            "return one per input"
        )
    checked = []
    for k, (j, x) in enumerate(zip(jacs, inputs)):
        arr = float_array(j, f"the Jacobian of Nonlinear {part.label} for input {k}")
        want = np.shape(x)[:-1] + (part.dim, np.shape(x)[-1])
        if arr.shape != want:
            raise DimensionError(
                f"the Jacobian of Nonlinear {part.label} for input {k} has shape {arr.shape}; for an "
                f"input of shape {np.shape(x)} it must be {want}"
            )
        if not np.isfinite(arr).all():
            raise DataError(f"the Jacobian of Nonlinear {part.label} for input {k} contains NaN or inf")
        checked.append(arr)
    return checked


def input_jacobians(part, inputs: list) -> list:
    """d fn / d input_k for each input, [..., out, d_k]: the user's, or central differences."""
    if part.jacobian is not None:
        return _checked_jacobians(part, part.jacobian(*inputs), inputs)
    # a family's part sees [..., count, d] inputs: the count of these inputs, which is 1 when
    # one member is cut out for GTSAM (see _gtsam_members), not the family's own count
    count = np.shape(inputs[0])[-2] if hasattr(part, "count") else None
    out = []
    for k, x in enumerate(inputs):
        cols = []
        for i in range(x.shape[-1]):
            h = 1e-6 * (1.0 + np.abs(x[..., i]))
            plus = [v.copy() for v in inputs]
            minus = [v.copy() for v in inputs]
            plus[k][..., i] += h
            minus[k][..., i] -= h
            diff = checked_output(part, part.fn(*plus), plus, count) - checked_output(
                part, part.fn(*minus), minus, count
            )
            cols.append(diff / (2.0 * h)[..., None])
        out.append(np.stack(cols, axis=-1))
    return out


def shaped_inputs(count, inputs: list) -> list:
    """Flattened [..., members*d] inputs as the function sees them ([..., count, d] for a family)."""
    if count is None:
        return inputs
    return [x.reshape(x.shape[:-1] + (count, x.shape[-1] // count)) for x in inputs]  # 0 rows too


def block_diagonal(jac: np.ndarray, count) -> sp.csr_matrix:
    """[count, out, d] member Jacobians as one sparse [count*out, count*d] matrix."""
    if count is None:
        return sp.csr_matrix(jac)
    n, out, d = jac.shape
    rows = (np.arange(n) * out)[:, None, None] + np.arange(out)[None, :, None]
    cols = (np.arange(n) * d)[:, None, None] + np.arange(d)[None, None, :]
    rows, cols = np.broadcast_arrays(rows, cols)
    return sp.csr_matrix((jac.ravel(), (rows.ravel(), cols.ravel())), shape=(n * out, n * d))


class SparseNonlinear:
    """The residual, its sparse Jacobian and Gauss-Newton for a graph with nonlinear means."""

    def __init__(self, assembly, layout):
        self.asm, self.layout = assembly, layout
        self.log_norm = assembly.log_norm

    def _inputs(self, term, z, w) -> list:
        return [apply(ez, z) + apply(ew, w) + e for ez, ew, e, _ in term.inputs]

    def residual(self, z, w) -> np.ndarray:
        asm = self.asm
        r = apply(asm.A, z) + apply(asm.B, w) + asm.c
        for term in asm.nonlinear:
            r = r + apply(term.place, call_part(term.part, term.count, self._inputs(term, z, w)))
        return r

    def jacobian(self, z: np.ndarray, w: np.ndarray) -> sp.csr_matrix:
        """dr/dz at one point (z [nz], w [nw]): A plus each part's place @ blockdiag(J_k) @ Ez_k."""
        jac = self.asm.A.copy()
        for term in self.asm.nonlinear:
            inputs = self._inputs(term, z, w)
            parts = input_jacobians(term.part, shaped_inputs(term.count, inputs))
            for (ez, _, _, _), jk in zip(term.inputs, parts):
                jac = jac + term.place @ (block_diagonal(jk, term.count) @ ez)
        return jac.tocsr()

    def value(self, z, w):
        rw = apply(self.asm.W, self.residual(z, w))
        return 0.5 * np.sum(rw * rw, axis=-1) + self.log_norm

    def gradient(self, z, w) -> tuple[np.ndarray, np.ndarray]:
        """(dF/dz, dF/dw); batch rows are linearised one at a time."""
        if z.ndim > 1 or w.ndim > 1:
            shape = np.broadcast_shapes(z.shape[:-1], w.shape[:-1])
            zb = np.broadcast_to(z, shape + z.shape[-1:]).reshape(-1, z.shape[-1])
            wb = np.broadcast_to(w, shape + w.shape[-1:]).reshape(-1, w.shape[-1])
            rows = [self.gradient(a, b) for a, b in zip(zb, wb)]
            if not rows:  # an empty batch
                return np.zeros(shape + z.shape[-1:]), np.zeros(shape + w.shape[-1:])
            return (
                np.stack([r[0] for r in rows]).reshape(shape + z.shape[-1:]),
                np.stack([r[1] for r in rows]).reshape(shape + w.shape[-1:]),
            )
        e = self.asm.W.T @ (self.asm.W @ self.residual(z, w))
        return self.jacobian(z, w).T @ e, self.input_jacobian(z, w).T @ e

    def input_jacobian(self, z, w) -> sp.csr_matrix:
        jac = self.asm.B.copy()
        for term in self.asm.nonlinear:
            parts = input_jacobians(term.part, shaped_inputs(term.count, self._inputs(term, z, w)))
            for (_, ew, _, _), jk in zip(term.inputs, parts):
                jac = jac + term.place @ (block_diagonal(jk, term.count) @ ew)
        return jac.tocsr()

    def hessian(self, z, w) -> sp.csc_matrix:
        return gauss_newton_hessian((self.asm.W @ self.jacobian(z, w)).tocsr(), self.layout)

    def factorisation(self, z, w, graph_name: str):
        from ._determinacy import undetermined_labels

        factor, free = factorise(self.hessian(z, w))
        if factor is None:
            names = ", ".join(f"'{n}'" for n in undetermined_labels(self.layout, free))
            raise IndeterminateError(
                f"graph '{graph_name}': latent(s) {names} are not determined by the factors at this "
                "point (the Gauss-Newton Hessian is singular along them); add a factor on each"
            )
        return factor

    @cached_property
    def pattern(self) -> sp.coo_matrix:
        """Every entry the Gauss-Newton Hessian can have, whatever the point (explicit zeros).

        A Jacobian entry that happens to be 0 at some point (sin at 0, say) would otherwise
        drop out of H's pattern and force a new symbolic analysis; on this fixed pattern the
        AMD ordering is done once per structure (see _determinacy.refactorise)."""
        jac = abs(self.asm.A).tocsr()
        for term in self.asm.nonlinear:
            members = 1 if term.count is None else term.count
            for ez, _, _, din in term.inputs:
                ones = np.ones((members, term.part.dim, din))
                jac = jac + abs(term.place) @ (
                    block_diagonal(ones if term.count else ones[0], term.count) @ abs(ez)
                )
        jw = (abs(self.asm.W) @ jac).tocsr()
        product = (jw.T @ jw).tocoo()
        return sp.coo_matrix((np.zeros(product.nnz), (product.row, product.col)), shape=product.shape)

    def gauss_newton(self, z, w, tol: float, max_iter: int, graph_name: str) -> np.ndarray:
        """The same damped Gauss-Newton as the dense backend, with sparse solves; the ordering
        and symbolic analysis of H are reused from one iteration to the next."""
        whiten = self.asm.W
        f = float(self.value(z, w))
        factor = None
        for _ in range(max_iter):
            rw = whiten @ self.residual(z, w)
            jw = (whiten @ self.jacobian(z, w)).tocsr()
            factor = refactorise(factor, gauss_newton_hessian(jw, self.layout, self.pattern))[0]
            if factor is None:
                factor = self.factorisation(z, w, graph_name)  # raises, naming the latents
            gradient = jw.T @ rw
            step = factor.solve(gradient)
            scale, f_trial = backtrack(lambda t: float(self.value(t, w)), z, step, f)
            if scale == 0.0:  # no step lowers F: converged to rounding, or stuck
                check_stationary(graph_name, step, gradient, z)
                return z
            z, f = z - scale * step, f_trial
            if np.max(np.abs(scale * step)) <= tol * (1.0 + np.max(np.abs(z))):
                return z
        check_stationary(graph_name, step, gradient, z, max_iter)
        return z


#: halvings of a Gauss-Newton step before it counts as not lowering F at all
BACKTRACKS = 40
#: a Newton step this small against the beliefs' scale means the point is stationary: F can no
#: longer be lowered in float64, and the mode is reached to about this relative accuracy
STATIONARY = 1e-6


def backtrack(value, z, step, f):
    """(scale, F there) of the first of step, step/2, ... that does not raise F; (0, f) if none."""
    scale = 1.0
    for _ in range(BACKTRACKS):
        f_trial = value(z - scale * step)
        if f_trial <= f + 1e-15 * abs(f):
            return scale, f_trial
        scale *= 0.5
    return 0.0, f


def check_stationary(graph_name: str, step, gradient, z, iterations: int | None = None) -> None:
    """ConvergenceError, with the gradient norm reached, unless the Newton step is negligible."""
    size = float(np.max(np.abs(step), initial=0.0))
    if size <= STATIONARY * (1.0 + float(np.max(np.abs(z), initial=0.0))):
        return
    why = f"after {iterations} iterations" if iterations else "when no step along its direction lowered F"
    raise ConvergenceError(
        f"graph '{graph_name}': Gauss-Newton stopped {why} without converging: gradient norm "
        f"{float(np.linalg.norm(gradient)):.3g}, Newton step {size:.3g}. Raise max_iter, start from a "
        "closer init=, or check the Nonlinear means and Jacobians"
    )


def undetermined_rows(hessian: np.ndarray) -> np.ndarray:
    """Entries of z along which a dense [..., n, n] Hessian is singular, judged scale-aware:
    after Jacobi scaling D^-1/2 H D^-1/2 (unit diagonal), so a 1e-6 variance beside a 1e6 prior
    is well posed, and only a direction free to rounding (about 1e-12) counts as undetermined."""
    diag = np.diagonal(hessian, axis1=-2, axis2=-1)
    if np.any(diag <= 0):
        return np.unique(np.nonzero(diag <= 0)[-1])
    root = np.sqrt(diag)
    scaled = hessian / (root[..., :, None] * root[..., None, :])
    values, vectors = np.linalg.eigh(scaled)
    weak = values < 1e-12 * scaled.shape[-1]
    if not weak.any():
        return np.zeros(0, dtype=int)
    moved = np.abs(vectors) > 1e-6
    return np.unique(np.nonzero(moved & weak[..., None, :])[-2])
