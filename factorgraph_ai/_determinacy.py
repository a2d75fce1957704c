"""Which latents the factors leave undetermined, read off the sparse LDL' factorisation.

H = J' Pi J is factored once (qdldl: LDL' with an AMD fill-reducing ordering). A pivot
D[j] that is zero, negative or tiny against H's own diagonal entry H[j, j] means the
factors leave a direction free; the direction is (I + L)^{-T} e_j, and the latents it
moves are named. The test is relative to each pivot's own diagonal, so a 1e-6 sensor
variance beside a 1e6 prior is well posed; no dense eigendecomposition is formed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import qdldl
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve_triangular

from ._errors import IndeterminateError

#: a pivot below this fraction of its diagonal entry is taken as zero (float64 has 16 digits;
#: a genuinely free direction leaves a pivot at rounding level, about 1e-16 of it)
PIVOT_TOLERANCE = 1e-12
_REGULARISATION = 1e-9  # added (relative to the diagonal) only to diagnose a failed factorisation
_MAX_NAMED = 12


class Factorisation:
    """P'HP = (I + L) D (I + L)' of a symmetric positive definite H, reused for every solve."""

    def __init__(self, hessian: sp.csc_matrix, lower, pivots: np.ndarray, perm: np.ndarray, solver):
        self.hessian = hessian
        self.lower, self.pivots, self.perm = lower, pivots, perm
        self.inverse_perm = np.empty_like(perm)
        self.inverse_perm[perm] = np.arange(perm.size)
        self._solver = solver
        self._selected: Any = None

    def __getstate__(self) -> dict:
        # qdldl's solver and the selected inverse (a closure) do not pickle: a copy (a
        # controller sent to a worker, deepcopy) factorises H again, to the same numbers
        return {**self.__dict__, "_solver": None, "_selected": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._solver = qdldl.Solver(self.hessian)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """H^{-1} rhs for rhs [n] or [n, k] (columns as multiple right-hand sides)."""
        if rhs.ndim == 1:
            return self._solver.solve(np.ascontiguousarray(rhs))
        if rhs.shape[1] == 0:  # an empty batch
            return np.zeros(rhs.shape)
        return np.stack([self._solver.solve(np.ascontiguousarray(col)) for col in rhs.T], axis=1)

    def inverse_entries(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """H^{-1}[rows[t], cols[t]] where (rows, cols) lie on the factor's pattern (selected inversion)."""
        if self._selected is None:
            self._selected = _selected_inverse(self.lower, self.pivots)
        return self._selected(self.inverse_perm[rows], self.inverse_perm[cols])


#: below this many packed entries (and for a narrow band) selected inversion runs in numpy:
#: loading numba and its cached loops costs 0.4 to 1 s per process, more than the numpy
#: block recurrences take up to a 10^4-step smoother; above it numba's loops win (3x at 10^5)
NUMPY_SELINV_LIMIT = 100_000
NUMPY_SELINV_MAX_BAND = 64


def _selected_inverse(lower, pivots: np.ndarray):
    from ._selinv_band import band_width, banded_selected_inverse

    if pivots.shape[0] <= NUMPY_SELINV_LIMIT and band_width(lower) <= NUMPY_SELINV_MAX_BAND:
        return banded_selected_inverse(lower, pivots)
    from ._selinv import selected_inverse

    return selected_inverse(lower, pivots)


def factorise(hessian: sp.csc_matrix) -> tuple[Factorisation | None, np.ndarray]:
    """(factorisation, indices of undetermined entries); the factorisation is None if any are."""
    n = hessian.shape[0]
    if n == 0:
        return None, np.zeros(0, dtype=int)
    diag = hessian.diagonal()
    untouched = np.flatnonzero(diag <= 0)
    if untouched.size:
        return None, untouched
    try:
        solver = qdldl.Solver(hessian)
    except RuntimeError:  # an exact zero pivot
        return None, _free_entries(hessian, diag)
    return _checked(hessian, diag, solver)


def _checked(hessian, diag, solver) -> tuple[Factorisation | None, np.ndarray]:
    lower, pivots, perm = solver.factors()
    perm = np.asarray(perm, dtype=np.int64)
    if np.any(pivots <= PIVOT_TOLERANCE * diag[perm]):
        return None, _free_entries(hessian, diag)
    return Factorisation(hessian, lower, pivots, perm, solver), np.zeros(0, dtype=int)


def refactorise(
    previous: Factorisation | None, hessian: sp.csc_matrix
) -> tuple[Factorisation | None, np.ndarray]:
    """factorise, keeping ``previous``'s AMD ordering and symbolic analysis when H has the same
    pattern (Gauss-Newton on one structure): only the numeric factorisation is redone, in
    place, so ``previous`` must not be used afterwards."""
    old = None if previous is None else previous.hessian
    same = (
        old is not None
        and old.shape == hessian.shape
        and np.array_equal(old.indptr, hessian.indptr)
        and np.array_equal(old.indices, hessian.indices)
    )
    if not same:
        return factorise(hessian)
    diag = hessian.diagonal()
    if np.any(diag <= 0):
        return None, np.flatnonzero(diag <= 0)
    try:
        previous._solver.update(hessian)  # type: ignore[union-attr]
    except RuntimeError:
        return None, _free_entries(hessian, diag)
    return _checked(hessian, diag, previous._solver)  # type: ignore[union-attr]


def _free_entries(hessian, diag) -> np.ndarray:
    """The entries moved by each free direction, from a slightly regularised factorisation."""
    solver = qdldl.Solver((hessian + sp.diags(_REGULARISATION * diag)).tocsc())
    lower, pivots, perm = solver.factors()
    perm = np.asarray(perm, dtype=np.int64)
    free = np.flatnonzero(pivots <= 1e3 * _REGULARISATION * diag[perm])
    upper = (sp.eye(perm.size, format="csr") + lower.T).tocsr()
    found: list[int] = []
    for j in free[:_MAX_NAMED]:
        unit = np.zeros(perm.size)
        unit[j] = 1.0
        direction = spsolve_triangular(upper, unit, lower=False)
        moved = np.abs(direction) > 1e-6 * np.max(np.abs(direction))
        found += [int(i) for i in perm[moved]]
    return np.unique(found) if found else perm[free]


def undetermined_labels(layout, entries: np.ndarray) -> list[str]:
    """Labels (x, x', x[3], ...) of undetermined entries of z, in packing order, deduplicated."""
    labels: list[str] = []
    for index in np.sort(entries):
        label = layout.slot_label(int(index))
        if label not in labels:
            labels.append(label)
        if len(labels) > _MAX_NAMED:
            break
    return labels


def check_determined(fe) -> None:
    if fe.undetermined:
        shown = fe.undetermined[:_MAX_NAMED]
        names = ", ".join(f"'{n}'" for n in shown) + (
            " and more" if len(fe.undetermined) > _MAX_NAMED else ""
        )
        raise IndeterminateError(
            f"graph '{fe.graph.name}': latent(s) {names} are not determined by the factors "
            "(no factor touches them, or the Hessian is singular along them). Add a factor on each, "
            "for example a weak prior g.gaussian(node, mean=0.0, variance=1e6)"
        )
