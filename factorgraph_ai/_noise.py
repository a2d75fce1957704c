"""Noise of a Gaussian factor: a variance, precision or covariance, as scalar, vector or matrix."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._errors import DataError, DimensionError, NoiseError
from .values import float_array


@dataclass(frozen=True)
class Noise:
    precision: np.ndarray  # [d, d], symmetric positive definite
    covariance: np.ndarray  # [d, d]
    logdet_covariance: float
    kind: str  # "variance" | "precision" | "covariance"
    shape: str  # "scalar" | "diagonal" | "full"
    given: object  # what the user passed, for printing

    @property
    def is_diagonal(self) -> bool:
        return self.shape != "full"

    def describe(self) -> str:
        if self.shape == "scalar":
            return f"{self.kind}={float(np.ravel(np.asarray(self.given))[0]):g}"
        if self.shape == "diagonal":
            return f"{self.kind}=diag({', '.join(f'{v:g}' for v in np.ravel(np.asarray(self.given)))})"
        return f"{self.kind}=full {self.precision.shape[0]}x{self.precision.shape[0]}"


def parse_noise_cached(
    cache: dict, factor: str, dim: int, variance=None, precision=None, covariance=None
) -> Noise:
    """parse_noise, memoised on the value: a graph declared node by node passes the same Q
    and R to every step, and parsing (symmetry, Cholesky, inverse) was most of the cost of a
    gaussian() call. A cache hit also shares one Noise between the factors, so a long
    per-node graph keeps fewer objects alive for the garbage collector to walk."""
    given = [
        (k, v) for k, v in (("variance", variance), ("precision", precision), ("covariance", covariance))
    ]
    given = [(k, v) for k, v in given if v is not None]
    if len(given) != 1:
        return parse_noise(factor, dim, variance, precision, covariance)  # raises, naming what was given
    kind, value = given[0]
    arr = _noise_array(factor, kind, value)  # the type checks first: text is not the number 1.0
    key = (kind, dim, arr.shape, arr.tobytes())
    noise = cache.get(key)
    if noise is None:
        noise = cache[key] = parse_noise(factor, dim, variance, precision, covariance)
    return noise


def parse_noise(factor: str, dim: int, variance=None, precision=None, covariance=None) -> Noise:
    given = [
        (k, v)
        for k, v in (("variance", variance), ("precision", precision), ("covariance", covariance))
        if v is not None
    ]
    if len(given) != 1:
        names = ", ".join(k for k, _ in given) or "none"
        raise NoiseError(
            f"factor '{factor}': give exactly one of variance=, precision=, covariance= (got {names})"
        )
    kind, value = given[0]
    arr = _noise_array(factor, kind, value)
    if not np.all(np.isfinite(arr)):
        raise NoiseError(f"factor '{factor}': {kind} contains NaN or inf")
    if arr.ndim == 0 or (arr.ndim == 1 and arr.shape[0] == 1 and dim != 1):
        shape = "scalar"
        mat = float(arr.reshape(())) * np.eye(dim) if arr.ndim == 0 else float(arr[0]) * np.eye(dim)
    elif arr.ndim == 1:
        if arr.shape[0] != dim:
            raise DimensionError(
                f"factor '{factor}': {kind} has {arr.shape[0]} entries but the factor's target has "
                f"dim {dim}; "
                f"give a scalar, {dim} per-component values, or a {dim}x{dim} matrix"
            )
        shape = "diagonal" if dim > 1 else "scalar"
        mat = np.diag(arr)
    elif arr.ndim == 2:
        if arr.shape != (dim, dim):
            raise DimensionError(
                f"factor '{factor}': {kind} matrix has shape {arr.shape}, the target has dim {dim}; "
                f"it must be {dim}x{dim}"
            )
        shape = (
            "full"
            if dim > 1 and np.any(arr != np.diag(np.diag(arr)))
            else ("scalar" if dim == 1 else "diagonal")
        )
        mat = arr
        if shape != "full":
            value = np.diag(arr)
    else:
        raise DimensionError(
            f"factor '{factor}': {kind} must be a scalar, a vector or a matrix, not shape {arr.shape}"
        )
    if not np.allclose(mat, mat.T, rtol=1e-10, atol=1e-12):
        raise NoiseError(
            f"factor '{factor}': the {kind} matrix is not symmetric; use (S + S.T) / 2 or check it"
        )
    try:
        chol = np.linalg.cholesky(mat)
    except np.linalg.LinAlgError:
        eig = np.linalg.eigvalsh(mat)
        raise NoiseError(
            f"factor '{factor}': the {kind} is not positive definite (smallest eigenvalue {eig.min():g}); "
            "every variance and precision must be > 0"
        ) from None
    logdet = 2.0 * float(np.sum(np.log(np.diag(chol))))
    mat = 0.5 * (mat + mat.T)
    if kind == "precision":
        precision, covariance, logdet_cov = mat, np.linalg.inv(mat), -logdet
    else:
        precision, covariance, logdet_cov = np.linalg.inv(mat), mat, logdet
    if not (np.all(np.isfinite(precision)) and np.all(np.isfinite(covariance))):
        raise NoiseError(
            f"factor '{factor}': the {kind} is too close to singular to invert in floating point "
            "(its inverse overflows); give values within about 1e-300 .. 1e300"
        )
    return Noise(0.5 * (precision + precision.T), covariance, logdet_cov, kind, shape, value)


@dataclass(frozen=True)
class FamilyNoise:
    """Per-member noise of a family factor: one [d, d] precision per member."""

    precision: np.ndarray  # [count, d, d]
    covariance: np.ndarray  # [count, d, d]
    logdet_covariance: float  # summed over the members
    kind: str
    shape: str  # "diagonal" | "full"

    @property
    def is_diagonal(self) -> bool:
        return self.shape != "full"

    def describe(self) -> str:
        count, dim = self.precision.shape[:2]
        return f"{self.kind} per member ({count} x {self.shape} {dim}x{dim})"


def is_per_member(value, dim: int, count: int) -> bool:
    """[count, d, d] matrices, or [count, d] vectors that cannot be read as one d x d matrix."""
    shape = np.shape(value)
    return len(shape) == 3 or (len(shape) == 2 and shape == (count, dim) and count != dim)


def parse_family_noise(factor: str, dim: int, count: int, kind: str, value) -> FamilyNoise:
    """Per-member variance ([count, d]), precision or covariance ([count, d, d])."""
    arr = _noise_array(factor, kind, value)
    if not np.all(np.isfinite(arr)):
        raise NoiseError(f"factor '{factor}': {kind} contains NaN or inf")
    if arr.shape not in ((count, dim), (count, dim, dim)):
        raise DimensionError(
            f"factor '{factor}' has {count} members of dim {dim}: a per-member {kind} must be "
            f"[{count}, {dim}] (diagonal) or [{count}, {dim}, {dim}], not {arr.shape}"
        )
    diagonal = arr.ndim == 2
    mat = np.einsum("ni,ij->nij", arr, np.eye(dim)) if diagonal else 0.5 * (arr + np.swapaxes(arr, 1, 2))
    if not diagonal and not np.allclose(arr, np.swapaxes(arr, 1, 2), rtol=1e-10, atol=1e-12):
        raise NoiseError(
            f"factor '{factor}': some member's {kind} matrix is not symmetric; use (S + S^T) / 2"
        )
    eig_min = np.linalg.eigvalsh(mat)[:, 0]
    if np.any(eig_min <= 0):
        bad = int(np.flatnonzero(eig_min <= 0)[0])
        raise NoiseError(
            f"factor '{factor}[{bad}]': the {kind} is not positive definite (smallest eigenvalue "
            f"{eig_min[bad]:g}); every variance and precision must be > 0"
        )
    logdet = float(np.sum(np.linalg.slogdet(mat)[1]))
    inverse = np.linalg.inv(mat)
    if kind == "precision":
        return FamilyNoise(mat, inverse, -logdet, kind, "diagonal" if diagonal else "full")
    return FamilyNoise(inverse, mat, logdet, kind, "diagonal" if diagonal else "full")


def member_precisions(noise, count: int) -> np.ndarray:
    """[count, d, d] precisions of a factor's members (a shared noise broadcast, not copied)."""
    if isinstance(noise, FamilyNoise):
        return noise.precision
    return np.broadcast_to(noise.precision, (count,) + noise.precision.shape)


def member_whitening(noise, count: int) -> np.ndarray:
    """[count, d, d] upper-triangular W with W'W = precision: the whitened residual is W r."""
    if isinstance(noise, FamilyNoise):
        return np.swapaxes(np.linalg.cholesky(noise.precision), 1, 2)
    return np.broadcast_to(np.linalg.cholesky(noise.precision).T, (count,) + noise.precision.shape)


def _noise_array(factor: str, kind: str, value) -> np.ndarray:
    """The noise as floats; text, None, complex or ragged values raise a NoiseError naming the factor."""
    try:
        return float_array(value, f"factor '{factor}': {kind}")
    except DataError as exc:
        raise NoiseError(str(exc)) from None
