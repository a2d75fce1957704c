"""Gradient flow on the free energy, mu <- mu + dt (D mu - rate dF/dmu), and the affine
steps a controller composes into one tick (a descent step, then a conditional mode)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ._errors import DataError, DivergenceError, IndeterminateError
from ._maps import AffineMaps
from ._nonlinear import undetermined_rows
from ._sparse import apply

if TYPE_CHECKING:
    from ._compile import Backend

_CHECK_EVERY = 50  # steps between finiteness checks: cheap, and early enough to name the culprit
#: a step map whose spectral radius exceeds 1 by more than this grows some direction every step
#: (rounding leaves a neutral direction, e.g. a latent of rate 0, at about 1e-15 from 1)
STABLE_RADIUS = 1.0 + 1e-9
#: a nonlinear descent whose step grew this many times beyond its first step is diverging
GROWTH_LIMIT = 1e3


@dataclass(frozen=True)
class AffineStep:
    """z <- z @ MT + w @ NT + n0 on packed beliefs z and inputs w (see FreeEnergy.layout).

    Steps compose with ``then``, so a controller's whole tick is one precomposed map.
    """

    MT: np.ndarray
    NT: np.ndarray
    n0: np.ndarray

    def __call__(self, z, w):
        return z @ self.MT + w @ self.NT + self.n0

    def fused(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, n0) with z_new = concat([z, w]) @ T + n0: the whole step as one product."""
        return np.vstack([self.MT, self.NT]), self.n0

    def alongside(self, other: AffineStep) -> AffineStep:
        """Both steps' changes, taken from the same (z, w): z + (self(z) - z) + (other(z) - z)."""
        eye = np.eye(self.MT.shape[0])
        return AffineStep(self.MT + other.MT - eye, self.NT + other.NT, self.n0 + other.n0)

    def then(self, other: AffineStep) -> AffineStep:
        """The step that applies self, then other (with the same inputs w)."""
        return AffineStep(self.MT @ other.MT, self.NT @ other.MT + other.NT, self.n0 @ other.MT + other.n0)


def spectral_radius(matrix: np.ndarray) -> tuple[float, int]:
    """(largest |eigenvalue| of a square map, the entry its eigenvector moves most)."""
    values, vectors = np.linalg.eig(matrix)
    k = int(np.argmax(np.abs(values)))
    return float(np.abs(values[k])), int(np.argmax(np.abs(vectors[:, k])))


def largest_stable_dt(flow: np.ndarray) -> float:
    """The largest dt with spectral radius of I + dt * flow at most 1 (0 if the flow itself grows).

    An eigenvalue l = a + ib of the flow gives |1 + dt l|^2 <= 1 exactly when dt <= -2a / |l|^2."""
    values = np.linalg.eigvals(flow)
    if np.any(values.real > 1e-12 * max(1.0, float(np.max(np.abs(values))))):
        return 0.0
    moving = values[np.abs(values) > 0]
    return float(np.min(-2.0 * moving.real / np.abs(moving) ** 2)) if moving.size else np.inf


def check_stable_step(layout, step: AffineStep, rate, dt) -> None:
    """DivergenceError naming the latent when dt is too large for the affine descent step.

    Only the step's own instability is an error here: a flow that grows in continuous time
    (generalised coordinates whose motion term D outruns the precisions) is the model's
    dynamics, which a finite descend reproduces; its overflow is still caught by check_bounded."""
    radius, entry = spectral_radius(step.MT.T)
    if radius <= STABLE_RADIUS:
        return
    limit = largest_stable_dt((step.MT.T - np.eye(step.MT.shape[0])) / dt)
    if limit == 0.0:
        return
    raise DivergenceError(
        f"descent would diverge: latent '{layout.slot_label(entry)}' grows by a factor {radius:.6g} "
        f"every step (rate={rate!r}, dt={dt!r}); the largest stable dt is {limit:.4g} at this rate. "
        "Use a smaller rate or dt: dt * rate * (largest curvature of F) must stay below 2"
    )


def descent_step(maps: AffineMaps, layout, rate, dt, terms=None) -> AffineStep:
    """One precomposed step mu <- mu + dt (D mu - rate dF/dmu) of the named terms (default: all)."""
    _check_dt(dt)
    r = layout.rate_vector(rate)[:, None]
    grad = maps.gradient_maps(terms)
    m = np.eye(layout.nz) + dt * (layout.motion_matrix() - r * grad.zz)
    return AffineStep(m.T.copy(), (-dt * r * grad.zw).T.copy(), -dt * r[:, 0] * grad.z0)


def conditional_mode(maps: AffineMaps, layout, free, terms=None) -> AffineStep:
    """Replace the ``free`` latents by their exact minimiser given all other latents and inputs:
    of the whole free energy, or of the factors named in ``terms`` only."""
    for name in free:
        if name not in layout.z_slices:
            raise DataError(
                f"conditional_mode: '{name}' is not a latent of graph '{maps.graph_name}' "
                f"({layout.latent_names})"
            )
    idx = np.concatenate([np.arange(layout.nz)[layout.z_slices[n]] for n in free])
    rest = np.setdiff1d(np.arange(layout.nz), idx)
    grad = maps.gradient_maps(terms)
    h_ff = grad.zz[np.ix_(idx, idx)]
    if undetermined_rows(h_ff).size:  # scale-aware: judged after Jacobi scaling
        raise IndeterminateError(
            f"graph '{maps.graph_name}': {free} are not determined by the factors when the other "
            "latents are held; add a factor on each"
        )
    inv = np.linalg.inv(h_ff)
    m = np.eye(layout.nz)
    m[idx] = 0.0
    m[np.ix_(idx, rest)] = -inv @ grad.zz[np.ix_(idx, rest)]
    n = np.zeros((layout.nz, layout.nw))
    n[idx] = -inv @ grad.zw[idx]
    n0 = np.zeros(layout.nz)
    n0[idx] = -inv @ grad.z0[idx]
    return AffineStep(m.T.copy(), n.T.copy(), n0)


def descend(backend: Backend, z: np.ndarray, w: np.ndarray, rate: Any, dt: float, steps: int) -> np.ndarray:
    """``steps`` steps of the gradient flow from packed beliefs z with inputs w (batch axes kept)."""
    _check_dt(dt)
    if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 0:
        raise DataError(f"steps must be a non-negative integer, got {steps!r}")
    layout = backend.layout
    shape = np.broadcast_shapes(z.shape[:-1], w.shape[:-1]) + (layout.nz,)
    z = np.broadcast_to(z, shape).copy()
    bound = 1e8 * (1.0 + np.max(np.abs(z), initial=0.0) + np.max(np.abs(w), initial=0.0))
    with np.errstate(all="ignore"):
        if backend.maps is not None:
            z = _affine_descend(backend.maps, layout, z, w, rate, dt, steps, bound)
        else:
            z = _relinearised_descend(backend, z, w, rate, dt, steps, bound)
    check_bounded(layout, z, bound, rate, dt, steps)
    return z


def _affine_descend(maps, layout, z, w, rate, dt, steps, bound):
    """The precomposed step, applied ``steps`` times (dense affine graphs)."""
    step = descent_step(maps, layout, rate, dt)
    check_stable_step(layout, step, rate, dt)
    forcing = w @ step.NT + step.n0  # the data are fixed during one descend call
    for i in range(steps):
        z = z @ step.MT + forcing
        if (i + 1) % _CHECK_EVERY == 0:
            check_bounded(layout, z, bound, rate, dt, i + 1)
    return z


def _relinearised_descend(backend, z, w, rate, dt, steps, bound):
    """The flow with the backend's gradient each step (sparse mat-vecs, or relinearised where
    nonlinear), watched for growth (see :class:`GrowthWatch`)."""
    layout = backend.layout
    r = layout.rate_vector(rate)
    d = layout.motion_matrix(sparse=True)
    linear = backend.is_affine
    hessian, forcing = backend.gradient_parts(w) if linear else (None, None)
    watch = GrowthWatch(backend, rate, dt, z, w)
    for i in range(steps):
        gz = apply(hessian, z) + forcing if linear else backend.gradient(z, w)[0]
        change = dt * (apply(d, z) - r * gz)
        z = z + change
        if not linear or i == 0 or (i + 1) % _CHECK_EVERY == 0:
            watch.check(change, z, i + 1)  # every step where nonlinear: one max beside a relinearisation
        if (i + 1) % _CHECK_EVERY == 0:
            check_bounded(layout, z, bound, rate, dt, i + 1)
    return z


class GrowthWatch:
    """Divergence of a nonlinear descent, caught by growth rather than by overflow.

    A stable flow's steps shrink or stay level; once a step is GROWTH_LIMIT times the first
    (or than the belief's own scale, when the first step was zero), still growing, and F has
    risen above its starting value (a flow leaving a saddle grows its steps too, but lowers F),
    the descent is diverging, and the latent whose entry moved most is named."""

    def __init__(self, backend: Backend, rate, dt, z0, w):
        self.backend, self.rate, self.dt, self.w = backend, rate, dt, w
        self.f0 = np.asarray(backend.value(z0, w))
        self.first: float | None = None
        self.last = 0.0

    def check(self, change: np.ndarray, z: np.ndarray, step: int) -> None:
        size = float(np.max(np.abs(change), initial=0.0))
        if self.first is None:
            self.first = max(size, 1e-9 * (1.0 + float(np.max(np.abs(z), initial=0.0))))
        growing = size > GROWTH_LIMIT * self.first and size > self.last
        self.last = size
        if not growing or not np.any(np.asarray(self.backend.value(z, self.w)) > self.f0):
            return
        entry = int(np.argmax(np.max(np.abs(change.reshape(-1, change.shape[-1])), axis=0)))
        raise DivergenceError(
            f"descent diverged at step {step}: latent '{self.backend.layout.slot_label(entry)}' moves "
            f"{size / self.first:.3g} times as far per step as at the start and still more each check "
            f"(rate={self.rate!r}, dt={self.dt!r}). Use a smaller rate or dt: dt * rate * (largest "
            "curvature of F) must stay below 2"
        )


def _check_dt(dt):
    if not isinstance(dt, (int, float, np.integer, np.floating)) or isinstance(dt, bool):
        raise DataError(f"dt must be a positive number, got {dt!r}")
    if not np.isfinite(dt) or dt <= 0:
        raise DataError(f"dt must be a positive number, got {dt!r}")


def check_bounded(layout, z: np.ndarray, bound: float, rate: Any, dt: float, step: int) -> None:
    """Raise DivergenceError, naming the latent, once beliefs are NaN, inf or beyond ``bound``."""
    bad = ~np.isfinite(z) | (np.abs(z) > bound)
    if not bad.any():
        return
    worst = {name: int(bad[..., sl].sum()) for name, sl in layout.z_slices.items()}
    name = max(worst, key=lambda k: worst[k])
    raise DivergenceError(
        f"descent diverged at step {step}: latent '{name}' grew without bound or became NaN "
        f"(rate={rate!r}, dt={dt!r}). Use a smaller rate or dt: for stability, dt * rate * "
        f"(largest curvature of F) must stay below 2"
    )
