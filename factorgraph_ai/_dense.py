"""The dense backend: every factor stacked into dense arrays, for small graphs.

r = A z + B w + c (+ C fn(inputs) where nonlinear) with the block-diagonal precision P,
all dense. For an affine graph the gradient, Hessian and mode are fixed affine maps of
(z, w) (see _maps.AffineMaps, what a controller's tick folds in); with nonlinear means the
residual is relinearised (damped Gauss-Newton, all batch rows at once). The arrays are
assembled straight into numpy, with no scipy.sparse object on the way: at a few dozen
latents, building those cost more than the whole dense compile.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
from scipy.linalg import lapack

from ._assemble import Assembly, NonlinearTerm, WhitenedGram, assemble, dense_precision
from ._determinacy import undetermined_labels
from ._errors import IndeterminateError
from ._layout import Layout
from ._maps import AffineMaps
from ._noise import mirror_lower
from ._nonlinear import (
    BACKTRACKS,
    call_part,
    check_stationary,
    input_jacobians,
    shaped_inputs,
    undetermined_rows,
)
from ._sparse import scaled_linear_solve
from .threads import small_products


class DenseBackend:
    """F, its derivatives, mode and covariance on dense arrays (affine or nonlinear graphs)."""

    name = "dense"

    #: above this many residual rows an affine graph's H = A'PA is formed from the whitened
    #: rows (W A)'(W A), factor by factor, not through the m x m precision: at 30 steps of the
    #: `fgai bench scale` smoother (180 rows) the products through P were most of the compile.
    #: Smaller graphs (every controller's) keep the products through P, bit for bit.
    WHITENED_GRAM_ABOVE = 64

    def __init__(self, graph, layout: Layout):
        self.graph_name, self.layout = graph.name, layout
        self._factors = tuple(graph.factors)  # as compiled: the graph may grow afterwards
        with small_products():
            white = _whitened_gram_for(graph, layout, self.WHITENED_GRAM_ABOVE)
            asm = assemble(graph, layout, dense=True, white=white)
            self.rows, self.log_norm = asm.rows, asm.log_norm
            self.A, self.B, self.c = asm.A, asm.B, asm.c
            self.nonlinear: list[NonlinearTerm] = asm.nonlinear
            self.is_affine = not asm.nonlinear
            self.maps: AffineMaps | None = None
            if self.is_affine:
                self.maps = AffineMaps(graph.name, self.A, self.B, self.c, None, self.rows)
                self.maps.precision_of = self._precision  # a bound method: the maps pickle
                if white is not None:
                    self.maps.set_latent_maps(white.maps())
            self.undetermined = self._undetermined(asm)

    def _precision(self) -> np.ndarray:
        return self.P

    @cached_property
    def P(self) -> np.ndarray:
        """The block-diagonal precision [m, m], formed on first use (a one-off mode and
        covariance of a larger graph never needs it)."""
        return dense_precision(self._factors)

    @cached_property
    def AT(self) -> np.ndarray:
        """A contiguous transpose: z @ A.T on a transposed view is several times slower per tick."""
        return np.ascontiguousarray(self.A.T)

    @cached_property
    def BT(self) -> np.ndarray:
        return np.ascontiguousarray(self.B.T)

    def _undetermined(self, asm: Assembly) -> list[str]:
        if self.maps is None:
            return undetermined_labels(self.layout, _untouched(asm))
        h = self.maps.latent_maps()[0]
        self._cholesky = _scaled_cholesky(h)
        return [] if self._cholesky is not None else undetermined_labels(self.layout, undetermined_rows(h))

    # -- residual and Jacobians -------------------------------------------------------------------
    def residual(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        r = z @ self.AT + w @ self.BT + self.c
        for term in self.nonlinear:
            out = call_part(term.part, term.count, _inputs(term, z, w))
            r = r + out @ term.place.T
        return r

    def jacobians(self, z: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.is_affine:
            return self.A, self.B
        batch = np.broadcast_shapes(z.shape[:-1], w.shape[:-1])
        jz = np.broadcast_to(self.A, batch + self.A.shape).copy()
        jw = np.broadcast_to(self.B, batch + self.B.shape).copy()
        for term in self.nonlinear:
            jacs = input_jacobians(term.part, shaped_inputs(term.count, _inputs(term, z, w)))
            for (ez, ew, _, _), jac in zip(term.inputs, jacs):
                jr = term.place @ _block_diagonal(jac, term.count)  # [..., m, d]
                jz = jz + jr @ ez
                jw = jw + jr @ ew
        return jz, jw

    # -- F and its derivatives ----------------------------------------------------------------------
    def value(self, z: np.ndarray, w: np.ndarray):
        if self.maps is not None:  # whitened once: r' P r = |z A'L + w B'L + c L|^2 with P = L L'
            wz, ww, wc = self.maps.whitened_maps(None)
            rw = z @ wz + w @ ww + wc
            return 0.5 * np.sum(rw * rw, axis=-1) + self.log_norm
        r = self.residual(z, w)
        return 0.5 * np.sum((r @ self.P) * r, axis=-1) + self.log_norm

    def gradient(self, z: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        e = self.residual(z, w) @ self.P
        jz, jw = self.jacobians(z, w)
        if self.is_affine:
            return e @ jz, e @ jw
        return np.einsum("...m,...mn->...n", e, jz), np.einsum("...m,...mn->...n", e, jw)

    def hessian(self, z: np.ndarray | None = None, w: np.ndarray | None = None) -> np.ndarray:
        """H (affine), or Gauss-Newton J' P J at (z, w)."""
        if self.maps is not None:
            return self.maps.latent_maps()[0].copy()
        jz, _ = self.jacobians(z, w)  # type: ignore[arg-type]
        return np.swapaxes(jz, -1, -2) @ self.P @ jz

    def gradient_parts(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H, g0) with dF/dz = z @ H + g0 (affine graphs; H is symmetric)."""
        zz, zw, z0 = self.maps.latent_maps()  # type: ignore[union-attr]
        return zz, w @ zw.T + z0

    def term_quadratic(self, name: str, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        if self.maps is not None:
            wz, ww, wc = self.maps.whitened_maps(name)
            rw = z @ wz + w @ ww + wc
            return np.sum(rw * rw, axis=-1)
        sl = self.rows[name]
        r = self.residual(z, w)[..., sl]
        return np.sum((r @ self.P[sl, sl]) * r, axis=-1)

    # -- mode and covariance --------------------------------------------------------------------------
    @cached_property
    def inverse_hessian(self) -> np.ndarray:
        """H^{-1} from the Cholesky factor of the determinacy check (LAPACK's potri): a third
        of the work of a general inverse."""
        chol, root = self._cholesky  # type: ignore[misc]
        with small_products():
            inv, info = lapack.dpotri(chol, lower=1)  # not in place: a copied backend may share it
        inv = mirror_lower(inv)  # the Cholesky factor has zeros above the diagonal (clean=1)
        inv /= root[:, None]  # in place: a fresh nz x nz array is page faults in a cold process
        inv /= root[None, :]
        return inv

    @cached_property
    def mode_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(mode_w, mode_0) with mode(w) = w @ mode_w.T + mode_0: fixed once, on first use."""
        _, zw, z0 = self.maps.latent_maps()  # type: ignore[union-attr]
        with small_products():  # negated in place (exact), no negated copy of the inverse
            mode_w, mode_0 = self.inverse_hessian @ zw, self.inverse_hessian @ z0
        return np.negative(mode_w, out=mode_w), np.negative(mode_0, out=mode_0)

    def _mode_of_constant(self, c: np.ndarray) -> np.ndarray:
        """mode_0 for the constant ``c``: the cached one for the graph's own, else formed anew
        (the rare scaled solve of huge data, see scaled_linear_solve)."""
        if c is self.c:
            return self.mode_map[1]
        with small_products():
            return -self.inverse_hessian @ (self.A.T @ (self.P @ c))

    def mode(self, w: np.ndarray, z0: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
        if self.maps is not None:
            mode_w = self.mode_map[0]
            return scaled_linear_solve(lambda ws, cs: ws @ mode_w.T + self._mode_of_constant(cs), w, self.c)
        shape = np.broadcast_shapes(z0.shape[:-1], w.shape[:-1]) + (self.layout.nz,)
        if 0 in shape[:-1]:  # an empty batch
            return np.zeros(shape)
        with small_products():
            return self.gauss_newton(np.broadcast_to(z0, shape).copy(), w, tol, max_iter)

    def covariance(self, z: np.ndarray | None, w: np.ndarray | None) -> np.ndarray:
        """The joint Laplace covariance [nz, nz] (or [..., nz, nz] at a batch of points)."""
        if self.maps is not None:
            return self.inverse_hessian
        with small_products():
            return np.linalg.inv(self.hessian(z, w))

    def gauss_newton(self, z: np.ndarray, w: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
        """Damped Gauss-Newton, all batch rows at once; rows stop on their own."""
        f = np.asarray(self.value(z, w))
        step = gradient = np.zeros_like(z)
        for _ in range(max_iter):
            jz, _ = self.jacobians(z, w)
            jtp = np.swapaxes(jz, -1, -2) @ self.P
            gradient = (jtp @ self.residual(z, w)[..., None])[..., 0]
            step = self._solve_rows(jtp @ jz, gradient)
            scale, f_trial, stuck = self._backtrack(z, w, step, f)
            if stuck.any():
                check_stationary(self.graph_name, step[stuck] if step.ndim > 1 else step, gradient, z)
            z, f = z - scale[..., None] * step, f_trial
            if np.max(np.abs(scale[..., None] * step)) <= tol * (1.0 + np.max(np.abs(z))) or stuck.all():
                return z
        check_stationary(self.graph_name, step, gradient, z, max_iter)
        return z

    def _backtrack(self, z, w, step, f):
        """(scale, F there, stuck) per row: halve the step where it does not lower F."""
        scale = np.ones(f.shape)
        for _ in range(BACKTRACKS):
            f_trial = np.asarray(self.value(z - scale[..., None] * step, w))
            worse = ~(f_trial <= f + 1e-15 * np.abs(f))
            if not worse.any():
                break
            scale = np.where(worse, 0.5 * scale, scale)
        stuck = worse  # rows no halving helped keep their point
        return np.where(stuck, 0.0, scale), np.where(stuck, f, f_trial), stuck

    def _solve_rows(self, hessian: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """H^{-1} rhs per batch row, or IndeterminateError naming the latents H leaves free there."""
        free = undetermined_rows(hessian)
        if free.size:
            names = ", ".join(f"'{n}'" for n in undetermined_labels(self.layout, free))
            raise IndeterminateError(
                f"graph '{self.graph_name}': latent(s) {names} are not determined by the factors at "
                "this point (the Gauss-Newton Hessian is singular along them); add a factor on each, "
                "or start from another init="
            )
        return np.linalg.solve(hessian, rhs[..., None])[..., 0]


def _whitened_gram_for(graph, layout: Layout, above: int) -> WhitenedGram | None:
    """The whitened-Gram accumulator for an affine graph of more than ``above`` rows, else None."""
    factors = graph.factors
    if any(f.residual.nonlinear for f in factors) or sum(f.members * f.dim for f in factors) <= above:
        return None
    return WhitenedGram(layout.nz, layout.nw)


def _inputs(term: NonlinearTerm, z: np.ndarray, w: np.ndarray) -> list:
    return [z @ ez.T + w @ ew.T + e for ez, ew, e, _ in term.inputs]


def _untouched(asm: Assembly) -> np.ndarray:
    """Latent entries that no factor's residual (affine or nonlinear input) uses."""
    used = np.any(asm.A != 0, axis=0)
    for term in asm.nonlinear:
        for ez, _, _, _ in term.inputs:
            used |= np.any(ez != 0, axis=0)
    return np.flatnonzero(~used)


#: a Cholesky pivot of the Jacobi-scaled H below this is a free direction; the same
#: threshold as the sparse backend's LDL' pivots (see _determinacy.PIVOT_TOLERANCE)
_PIVOT_TOLERANCE = 1e-12


def _scaled_cholesky(h: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(L, sqrt(diag H)) with L L' = D^-1/2 H D^-1/2, or None where H is not well determined.

    Judged scale-aware (unit diagonal, see undetermined_rows): one Cholesky, so a determined
    graph never pays for the eigendecomposition that names the free latents, and the
    inverse reuses the factor."""
    diag = np.diagonal(h)
    if not np.all(diag > 0) or not np.all(np.isfinite(diag)):
        return None
    root = np.sqrt(diag)
    scaled = h / root[:, None]
    scaled /= root[None, :]  # in place, the same numbers as h / root[:, None] / root[None, :]
    # LAPACK's potrf straight from scipy, factorising in place (the transpose of the symmetric
    # ``scaled`` is the Fortran-ordered array potrf works on): np.linalg.cholesky's dispatch
    # and copies cost a cold process ~150 us at nz = 120; potri then takes the factor as it is.
    # Called inside DenseBackend's small_products block (one BLAS thread).
    chol, info = lapack.dpotrf(scaled.T, lower=1, clean=1, overwrite_a=1)
    if info != 0:
        return None
    return (chol, root) if bool(np.all(np.diagonal(chol) ** 2 > _PIVOT_TOLERANCE)) else None


def _block_diagonal(jac: np.ndarray, count) -> np.ndarray:
    """[..., count, out, d] member Jacobians as [..., count*out, count*d] (dense: small graphs)."""
    if count is None:
        return jac
    out, d = jac.shape[-2:]
    full = np.zeros(jac.shape[:-3] + (count, out, count, d))
    idx = np.arange(count)
    full[..., idx, :, idx, :] = np.moveaxis(jac, -3, 0)
    return full.reshape(jac.shape[:-3] + (count * out, count * d))
