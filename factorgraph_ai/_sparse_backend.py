"""The sparse backend: whitened sparse maps and one LDL' factorisation, for large graphs.

Affine graphs factor H = J'PJ once at compile time and reuse it for every mode call,
batch row and marginal; graphs with nonlinear means relinearise (Gauss-Newton with sparse
solves) and keep one symbolic analysis (the AMD ordering) per structure across iterations
(see _determinacy.refactorise). Nothing it stores grows with the square of the graph.
"""

from __future__ import annotations

import numpy as np

from ._assemble import Assembly, assemble
from ._determinacy import Factorisation, factorise, undetermined_labels
from ._errors import DataError
from ._layout import Layout
from ._nonlinear import SparseNonlinear
from ._sparse import SparseAffine, apply, joint_block, marginals


class SparseBackend:
    """F, its derivatives, mode and marginals with scipy.sparse maps (affine or nonlinear graphs)."""

    name = "sparse"
    maps = None  # the controllers' precomposed maps are dense (see _maps.AffineMaps)

    def __init__(self, graph, layout: Layout):
        self.graph_name, self.layout = graph.name, layout
        self.assembly = asm = assemble(graph, layout)
        self.rows, self.log_norm = asm.rows, asm.log_norm
        self.is_affine = not asm.nonlinear
        self.affine: SparseAffine | None = None
        self.nonlinear: SparseNonlinear | None = None
        self.factorisation: Factorisation | None = None
        if self.is_affine:
            self.affine = SparseAffine(asm, layout)
            self.factorisation, free = factorise(self.affine.hessian)
        else:
            self.nonlinear = SparseNonlinear(asm, layout)
            free = _untouched(asm)
        self.undetermined = undetermined_labels(layout, free)

    def _part(self) -> SparseAffine | SparseNonlinear:
        return self.affine if self.affine is not None else self.nonlinear  # type: ignore[return-value]

    def residual(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        asm = self.assembly
        if self.nonlinear is None:
            return apply(asm.A, z) + apply(asm.B, w) + asm.c
        return self.nonlinear.residual(z, w)

    def jacobians(self, z: np.ndarray, w: np.ndarray) -> tuple:
        """Sparse dr/dz and dr/dw (at one point z [nz], w [nw] with nonlinear means)."""
        if self.nonlinear is None:
            return self.assembly.A, self.assembly.B
        return self.nonlinear.jacobian(z, w), self.nonlinear.input_jacobian(z, w)

    def value(self, z: np.ndarray, w: np.ndarray):
        return self._part().value(z, w)

    def gradient(self, z: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._part().gradient(z, w)

    def hessian(self, z: np.ndarray | None = None, w: np.ndarray | None = None):
        if self.affine is not None:
            return self.affine.hessian.copy()
        return self.nonlinear.hessian(z, w)  # type: ignore[union-attr]

    def gradient_parts(self, w: np.ndarray):
        """(H, g0) with dF/dz = H z + g0 (affine graphs): what descend's mat-vecs need."""
        part = self.affine
        return part.hessian, apply(part.AwT, apply(part.Bw, w) + part.cw)  # type: ignore[union-attr]

    def term_quadratic(self, name: str, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        sl = self.rows[name]
        whiten = self.assembly.W
        assert whiten is not None  # assembled sparse, so the whitening is there
        whitened = apply(whiten[sl][:, sl], self.residual(z, w)[..., sl])
        return np.sum(whitened * whitened, axis=-1)

    def mode(self, w: np.ndarray, z0: np.ndarray, tol: float, max_iter: int) -> np.ndarray:
        if self.affine is not None:
            return self.affine.mode(self.factorisation, w)
        nz = self.layout.nz
        shape = np.broadcast_shapes(z0.shape[:-1], w.shape[:-1])
        zb = np.broadcast_to(z0, shape + (nz,)).reshape(-1, nz)
        wb = np.broadcast_to(w, shape + (self.layout.nw,)).reshape(-1, self.layout.nw)
        solve = self.nonlinear.gauss_newton  # type: ignore[union-attr]
        rows = [solve(a.copy(), b, tol, max_iter, self.graph_name) for a, b in zip(zb, wb)]
        return np.stack(rows).reshape(shape + (nz,)) if rows else np.zeros(shape + (nz,))

    def factorisation_at(self, z: np.ndarray | None, w: np.ndarray | None) -> Factorisation:
        if self.affine is not None:
            return self.factorisation  # type: ignore[return-value]
        if z is None or w is None or z.ndim > 1 or w.ndim > 1:
            raise DataError("the sparse backend's nonlinear covariance takes one data row, not a batch")
        return self.nonlinear.factorisation(z, w, self.graph_name)  # type: ignore[union-attr]

    def marginals(self, z: np.ndarray | None, w: np.ndarray | None) -> dict:
        return marginals(self.factorisation_at(z, w), self.layout)

    def joint(self, entries: np.ndarray, z: np.ndarray | None, w: np.ndarray | None) -> np.ndarray:
        return joint_block(self.factorisation_at(z, w), entries)


def _untouched(asm: Assembly) -> np.ndarray:
    """Latent entries that no factor's residual (affine or nonlinear input) uses."""
    used = asm.A.getnnz(axis=0) > 0
    for term in asm.nonlinear:
        for ez, _, _, _ in term.inputs:
            used |= ez.getnnz(axis=0) > 0
    return np.flatnonzero(~used)
