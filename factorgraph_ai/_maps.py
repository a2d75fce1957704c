"""The precomposed maps of a dense affine graph: what a controller folds into its tick.

Only an affine graph compiled dense has them (``FreeEnergy.maps``): with r = A z + B w + c
and the block-diagonal precision P, the gradient of F is a fixed affine map of (z, w), and
each factor's whitened residual is one product. Every product here is computed on first
use and cached, so a one-off ``mode`` or ``covariance`` never pays for them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from ._errors import DataError


@dataclass(frozen=True)
class GradientMaps:
    """dF/dz = z @ zz.T + w @ zw.T + z0 and dF/dw = z @ wz.T + w @ ww.T + w0 (affine graphs)."""

    zz: np.ndarray
    zw: np.ndarray
    z0: np.ndarray
    wz: np.ndarray
    ww: np.ndarray
    w0: np.ndarray


class AffineMaps:
    """Gradient maps and whitened residual maps of all terms of F or of named factors."""

    def __init__(
        self,
        graph_name: str,
        a: np.ndarray,
        b: np.ndarray,
        c: np.ndarray,
        p: np.ndarray | None,
        rows: Mapping,
    ):
        self.graph_name = graph_name
        self.A, self.B, self.c = a, b, c
        self._precision = p
        #: where P comes from when it was not given (the dense backend forms it on first use)
        self.precision_of: Callable[[], np.ndarray] | None = None
        self.rows = rows  # factor name -> slice of the stacked residual
        self._gradient: dict = {}
        self._whitened: dict = {}
        self._latent: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def P(self) -> np.ndarray:
        """The block-diagonal precision [m, m] of the stacked residual."""
        if self._precision is None:
            assert self.precision_of is not None, "AffineMaps needs P or precision_of"
            self._precision = self.precision_of()
        return self._precision

    def set_latent_maps(self, maps: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """(zz, zw, z0) formed by the caller another way (see DenseBackend.WHITENED_GRAM_ABOVE)."""
        self._latent = maps

    def term_rows(self, name: str) -> slice:
        """The rows of the stacked residual that belong to factor ``name`` (its term of F)."""
        if name in self.rows:
            return self.rows[name]
        raise DataError(f"graph '{self.graph_name}' has no factor '{name}'; factors: {list(self.rows)}")

    def gradient_maps(self, terms=None) -> GradientMaps:
        """The affine maps of the gradient; ``terms`` restricts them to the named factors' terms."""
        key = None if terms is None else tuple(terms)
        if key not in self._gradient:
            m = self.c.shape[0]
            rows = (
                np.arange(m)
                if key is None
                else np.concatenate([np.arange(m)[self.term_rows(t)] for t in key])
            )
            self._gradient[key] = self._maps_of_rows(rows)
        return self._gradient[key]

    def latent_maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(zz, zw, z0) of all terms: what mode and covariance need, without the input half
        (dF/dw) that only a controller reads. The same products as gradient_maps(), bit for bit."""
        if self._latent is None and None in self._gradient:
            full = self._gradient[None]
            return full.zz, full.zw, full.z0
        if self._latent is None:
            ap = self.A.T @ self.P
            self._latent = (ap @ self.A, ap @ self.B, ap @ self.c)
        return self._latent

    def _maps_of_rows(self, rows: np.ndarray) -> GradientMaps:
        a, b, c = self.A[rows], self.B[rows], self.c[rows]
        p = self.P[np.ix_(rows, rows)]  # block diagonal: whole factors keep their own block
        ap, bp = a.T @ p, b.T @ p
        return GradientMaps(ap @ a, ap @ b, ap @ c, bp @ a, bp @ b, bp @ c)

    def whitened_maps(self, name: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The whitened residual maps ``(A'L, B'L, cL)`` of all terms (``name=None``) or of one factor.

        With P = L L' (Cholesky of the precision), the whitened residual of packed beliefs ``z``
        [.., nz] and inputs ``w`` [.., nw] is ``rw = z @ A'L + w @ B'L + cL``, and
        F = 1/2 |rw|^2 + log_norm. Controllers read F and each factor's prediction error from
        one product per tick."""
        if name not in self._whitened:
            sl = slice(None) if name is None else self.term_rows(name)
            chol = np.linalg.cholesky(self.P[sl, sl])
            self._whitened[name] = (
                np.ascontiguousarray(self.A[sl].T @ chol),
                np.ascontiguousarray(self.B[sl].T @ chol),
                self.c[sl] @ chol,
            )
        return self._whitened[name]
