"""Noise of a Gaussian factor: a variance, precision, covariance or standard deviation (sigma).

Variance, precision and covariance are a scalar, a vector (diagonal) or a matrix; sigma
(GTSAM's noiseModel.Isotropic.Sigma and Diagonal.Sigmas) is a scalar or a vector of
standard deviations, read as the variance sigma**2. Exactly one is given. A noise whose
precision or covariance leaves the float64 range (a variance of 1e-310 has the precision
1e310, which is inf) is refused by name, not carried on as inf or NaN.
"""

from __future__ import annotations

import contextlib
import struct
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import lapack

from ._errors import DataError, DimensionError, NoiseError
from .threads import small_products
from .values import float_array


@dataclass(frozen=True)
class Noise:
    precision: np.ndarray  # [d, d], symmetric positive definite
    covariance: np.ndarray  # [d, d]
    logdet_covariance: float
    kind: str  # "variance" | "precision" | "covariance" | "sigma"
    shape: str  # "scalar" | "diagonal" | "full"
    given: object  # what the user passed, for printing

    @cached_property
    def whitening(self) -> np.ndarray:
        """Upper-triangular W [d, d] with W'W = precision, formed once: a graph declared node by
        node shares one Noise between its factors, and compiling asked for it per factor."""
        return np.linalg.cholesky(self.precision).T

    def describe(self) -> str:
        if self.shape == "scalar":
            return f"{self.kind}={float(np.ravel(np.asarray(self.given))[0]):g}"
        if self.shape == "diagonal":
            return f"{self.kind}=diag({', '.join(f'{v:g}' for v in np.ravel(np.asarray(self.given)))})"
        return f"{self.kind}=full {self.precision.shape[0]}x{self.precision.shape[0]}"


KINDS = ("variance", "precision", "covariance", "sigma")
_F64 = np.dtype(np.float64)
_pack_double = struct.Struct("=d").pack  # a float's bytes, as np.array(x).tobytes() gives them


def the_one_noise(factor: str, **given) -> tuple[str, object]:
    """(kind, value) of the one noise keyword given; NoiseError naming them otherwise."""
    passed = [(k, v) for k, v in given.items() if v is not None]
    if len(passed) != 1:
        names = ", ".join(k for k, _ in passed) or "none"
        raise NoiseError(
            f"factor '{factor}': give exactly one of variance=, precision=, covariance=, sigma= "
            f"(got {names}); sigma= is a standard deviation, the others as named"
        )
    return passed[0]


def one_noise(factor: str, variance, precision, covariance, sigma) -> tuple[str, object]:
    """the_one_noise without building keyword dicts: the per-call path of gaussian()."""
    if (variance is None) + (precision is None) + (covariance is None) + (sigma is None) != 3:
        the_one_noise(factor, variance=variance, precision=precision, covariance=covariance, sigma=sigma)
    if covariance is not None:
        return "covariance", covariance
    if variance is not None:
        return "variance", variance
    if precision is not None:
        return "precision", precision
    return "sigma", sigma


def parse_noise_cached(cache: dict, factor: str, dim: int, kind: str, value) -> Noise:
    """parse_noise, memoised on the value: a graph declared node by node passes the same Q
    and R to every step, and parsing (symmetry, Cholesky, inverse) was most of the cost of a
    gaussian() call. A cache hit also shares one Noise between the factors, so a long
    per-node graph keeps fewer objects alive for the garbage collector to walk.

    The key is the value's exact bytes and shape (a float array or a Python float, whose
    bytes are those of the 0-d array it becomes), so a hit means the same numbers; every
    other value goes through the type checks first (text is not the number 1.0)."""
    if type(value) is np.ndarray and value.dtype is _F64:
        key = (kind, dim, value.shape, value.tobytes())
    elif type(value) is float:
        key = (kind, dim, (), _pack_double(value))
    else:
        value = _noise_array(factor, kind, value)
        key = (kind, dim, value.shape, value.tobytes())
    noise = cache.get(key)
    if noise is None:
        noise = cache[key] = parse_noise(factor, dim, kind, value)
    return noise


def _as_variance(factor: str, arr: np.ndarray, per_member: bool = False) -> np.ndarray:
    """sigma (a scalar or a vector of standard deviations; [count, d] per member) as sigma**2."""
    if arr.ndim > (2 if per_member else 1):
        raise DimensionError(
            f"factor '{factor}': sigma= takes a scalar or a vector of standard deviations, not a "
            f"matrix of shape {arr.shape}; give a full matrix as covariance="
        )
    if np.any(arr <= 0):
        raise NoiseError(f"factor '{factor}': every sigma must be > 0, got {arr.ravel().tolist()}")
    if np.any(arr > _SIGMA_RANGE) or np.any(arr < 1.0 / _SIGMA_RANGE):
        raise NoiseError(
            f"factor '{factor}': a sigma of {float(np.max(arr) if np.any(arr > 1) else np.min(arr)):.3g} "
            "gives a variance outside the float64 range the toolkit computes in (every sigma between "
            "1e-75 and 1e75); rescale the units of the factor's nodes"
        )
    return arr * arr


def parse_noise(factor: str, dim: int, kind: str, value) -> Noise:
    """The Noise of one factor (shared by a family's members) from ``kind`` = ``value``."""
    arr = _noise_array(factor, kind, value).copy()  # a copy: the user's buffer may be refilled
    given = arr.copy()
    if not np.isfinite(arr).all():
        raise NoiseError(f"factor '{factor}': {kind} contains NaN or inf")
    if kind == "sigma":
        arr = _as_variance(factor, arr)
    if arr.ndim == 0 or (arr.ndim == 1 and arr.shape[0] == 1 and dim != 1):
        return _diagonal_noise(factor, kind, np.full(dim, float(arr.reshape(-1)[0])), "scalar", given)
    if arr.ndim == 1:
        if arr.shape[0] != dim:
            raise DimensionError(
                f"factor '{factor}': {kind} has {arr.shape[0]} entries but the factor's target has "
                f"dim {dim}; "
                f"give a scalar, {dim} per-component values, or a {dim}x{dim} matrix"
            )
        return _diagonal_noise(factor, kind, arr, "diagonal" if dim > 1 else "scalar", given)
    if arr.ndim == 2:
        if arr.shape != (dim, dim):
            raise DimensionError(
                f"factor '{factor}': {kind} matrix has shape {arr.shape}, the target has dim {dim}; "
                f"it must be {dim}x{dim}"
            )
        diag = arr.diagonal()
        if dim == 1 or np.count_nonzero(arr) == np.count_nonzero(diag):  # no off-diagonal entry
            shape = "scalar" if dim == 1 else "diagonal"
            return _diagonal_noise(factor, kind, diag.copy(), shape, diag.copy())
        return _full_noise(factor, kind, arr, given)
    raise DimensionError(
        f"factor '{factor}': {kind} must be a scalar, a vector or a matrix, not shape {arr.shape}"
    )


def _diagonal_noise(factor: str, kind: str, entries: np.ndarray, shape: str, given) -> Noise:
    """A diagonal (or scalar) noise from its entries: no factorisation or inverse is needed,
    and the numbers are the ones Cholesky and inv give on a diagonal matrix, bit for bit."""
    if not (entries > 0).all():
        raise NoiseError(
            f"factor '{factor}': the {kind} is not positive definite (smallest eigenvalue "
            f"{float(entries.min()):g}); every variance and precision must be > 0"
        )
    inside = _inside_range(entries)
    with np.errstate(over="ignore", divide="ignore") if not inside else contextlib.nullcontext():
        mat, inverse = np.diag(entries), np.diag(1.0 / entries)  # 1/1e-320 is inf: refused below
    precision, covariance = (mat, inverse) if kind == "precision" else (inverse, mat)
    if not inside:
        _check_range(factor, kind, precision, covariance)
    logdet = 2.0 * float(np.sum(np.log(np.sqrt(entries))))
    return Noise(precision, covariance, -logdet if kind == "precision" else logdet, kind, shape, given)


def _full_noise(factor: str, kind: str, mat: np.ndarray, given) -> Noise:
    """A full matrix noise: symmetry, positive definiteness, inverse, range. LAPACK's
    potrf / potri straight from scipy: numpy.linalg's cholesky and inv cost about 15 us
    each on a 4x4 (error-state contexts and type dispatch), most of a small graph's parse."""
    # np.allclose(mat, mat.T, rtol=1e-10, atol=1e-12), written out: allclose costs ten times more
    if (np.abs(mat - mat.T) > 1e-12 + 1e-10 * np.abs(mat.T)).any():
        raise NoiseError(
            f"factor '{factor}': the {kind} matrix is not symmetric; use (S + S.T) / 2 or check it"
        )
    mat = 0.5 * mat + 0.5 * mat.T  # halves first: 1e308 + 1e308 would overflow
    with small_products():  # OpenBLAS's threaded potrf took 40 ms on a 12 x 12 on busy cores
        chol, info = lapack.dpotrf(mat, lower=1, clean=1)
        if info != 0 or not np.isfinite(chol).all():
            _logdet(factor, kind, mat)  # raises, naming the smallest eigenvalue
        lower, _ = lapack.dpotri(chol, lower=1)
    logdet = 2.0 * float(np.sum(np.log(chol.diagonal())))
    inverse = mirror_lower(lower)
    precision, covariance = (mat, inverse) if kind == "precision" else (inverse, mat)
    logdet_cov = -logdet if kind == "precision" else logdet
    if not (
        _inside_range(np.abs(np.concatenate((precision.diagonal(), covariance.diagonal()))))
        and np.isfinite(inverse).all()
    ):
        _check_range(factor, kind, precision, covariance)
    return Noise(precision, covariance, logdet_cov, kind, "full", given)


def mirror_lower(lower: np.ndarray) -> np.ndarray:
    """The symmetric matrix of potri's output, whose strict upper triangle is zero (its input
    was a Cholesky factor with zeros above the diagonal): L + L' with the diagonal halved
    back, the same numbers as np.tril(L) + np.tril(L, -1).T at a seventh of the cost."""
    full = lower + lower.T
    full.flat[:: full.shape[0] + 1] *= 0.5  # exact: the diagonal was doubled
    return full


def _inside_range(positive: np.ndarray) -> bool:
    """Every entry (positive) clearly inside [1/_RANGE, _RANGE], its reciprocal too: the quick
    accept before _check_range, which names the entry that is not."""
    return bool(positive.min() > _INSIDE_LOW and positive.max() < _INSIDE_HIGH)


def _logdet(factor: str, kind: str, mat: np.ndarray) -> float:
    """ln|mat| from its Cholesky factor; NoiseError if it is not positive definite."""
    try:
        chol = np.linalg.cholesky(mat)
    except np.linalg.LinAlgError:
        with np.errstate(all="ignore"):
            eig = np.linalg.eigvalsh(mat) if np.all(np.isfinite(mat)) else np.array([np.nan])
        raise NoiseError(
            f"factor '{factor}': the {kind} is not positive definite (smallest eigenvalue {eig.min():g}); "
            "every variance and precision must be > 0"
        ) from None
    return 2.0 * float(np.sum(np.log(np.diag(chol))))


#: a precision or covariance entry beyond this (or a nonzero one below its inverse) leaves too
#: little float64 range for the products of compiling (r' Pi r, J' Pi J): 1e150 squared is 1e300
_RANGE = 1e150
_SIGMA_RANGE = 1e75  # its square is _RANGE
_INSIDE_LOW, _INSIDE_HIGH = 1.0001 / _RANGE, _RANGE / 1.0001  # reciprocals inside too


def _check_range(factor: str, kind: str, precision: np.ndarray, covariance: np.ndarray) -> None:
    """NoiseError, naming the factor, for a noise whose precision or covariance leaves float64."""
    for what, mat in (("precision", precision), ("covariance", covariance)):
        finite = np.isfinite(mat)
        diag = np.abs(np.where(finite, mat, np.inf).diagonal(axis1=-2, axis2=-1))
        bad = (diag > _RANGE) | (diag < 1.0 / _RANGE)
        if finite.all() and not bad.any():
            continue
        given = precision if kind == "precision" else covariance  # what the user wrote
        entry = np.abs(np.diagonal(given, axis1=-2, axis2=-1))[bad] if bad.any() else given.ravel()
        raise NoiseError(
            f"factor '{factor}': a {kind} with the entry {float(entry.ravel()[0]):.3g} gives a {what} "
            f"outside the float64 range the toolkit computes in (every variance and precision "
            f"between 1e-150 and 1e150); rescale the units of the factor's nodes"
        )


@dataclass(frozen=True)
class FamilyNoise:
    """Per-member noise of a family factor: one [d, d] precision per member."""

    precision: np.ndarray  # [count, d, d]
    covariance: np.ndarray  # [count, d, d]
    logdet_covariance: float  # summed over the members
    kind: str
    shape: str  # "diagonal" | "full"

    def describe(self) -> str:
        count, dim = self.precision.shape[:2]
        return f"{self.kind} per member ({count} x {self.shape} {dim}x{dim})"


def is_per_member(value, dim: int, count: int) -> bool:
    """[count, d, d] matrices, or [count, d] vectors that cannot be read as one d x d matrix."""
    shape = np.shape(value)
    return len(shape) == 3 or (len(shape) == 2 and shape == (count, dim) and count != dim)


def parse_family_noise(factor: str, dim: int, count: int, kind: str, value) -> FamilyNoise:
    """Per-member variance or sigma ([count, d]), precision or covariance ([count, d, d])."""
    arr = _noise_array(factor, kind, value).copy()  # a copy: the user's buffer may be refilled
    if not np.all(np.isfinite(arr)):
        raise NoiseError(f"factor '{factor}': {kind} contains NaN or inf")
    if kind == "sigma":
        if arr.ndim != 2:
            raise DimensionError(
                f"factor '{factor}': a per-member sigma is [{count}, {dim}] standard deviations, "
                f"not {arr.shape}; give full matrices as covariance="
            )
        arr = _as_variance(factor, arr, per_member=True)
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
    with np.errstate(all="ignore"):
        inverse = np.linalg.inv(mat)
    precision, covariance = (mat, inverse) if kind == "precision" else (inverse, mat)
    _check_range(factor, kind, precision, covariance)
    return FamilyNoise(
        precision,
        covariance,
        (-1 if kind == "precision" else 1) * logdet,
        kind,
        "diagonal" if diagonal else "full",
    )


def member_precisions(noise, count: int) -> np.ndarray:
    """[count, d, d] precisions of a factor's members (a shared noise broadcast, not copied)."""
    if isinstance(noise, FamilyNoise):
        return noise.precision
    return np.broadcast_to(noise.precision, (count,) + noise.precision.shape)


def member_whitening(noise, count: int) -> np.ndarray:
    """[count, d, d] upper-triangular W with W'W = precision: the whitened residual is W r."""
    if isinstance(noise, FamilyNoise):
        return np.swapaxes(np.linalg.cholesky(noise.precision), 1, 2)
    return np.broadcast_to(noise.whitening, (count,) + noise.precision.shape)


def _noise_array(factor: str, kind: str, value) -> np.ndarray:
    """The noise as floats; text, None, complex or ragged values raise a NoiseError naming the factor."""
    try:
        return float_array(value, f"factor '{factor}': {kind}")
    except DataError as exc:
        raise NoiseError(str(exc)) from None
