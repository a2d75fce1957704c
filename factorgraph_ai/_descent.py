"""Gradient flow on the free energy, mu <- mu + dt (D mu - rate dF/dmu), and the affine
steps a controller composes into one tick (a descent step, then a conditional mode)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._errors import DataError, DivergenceError, IndeterminateError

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


def check_stable_step(fe, step: AffineStep, rate, dt) -> None:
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
        f"descent would diverge: latent '{fe.layout.slot_label(entry)}' grows by a factor {radius:.6g} "
        f"every step (rate={rate!r}, dt={dt!r}); the largest stable dt is {limit:.4g} at this rate. "
        "Use a smaller rate or dt: dt * rate * (largest curvature of F) must stay below 2"
    )


def descent_step(fe, rate, dt, terms=None) -> AffineStep:
    _check_dt(dt)
    _require_affine(fe, "descent_step")
    r = fe.layout.rate_vector(rate)[:, None]
    maps = fe.gradient_maps(terms)
    m = np.eye(fe.layout.nz) + dt * (fe.layout.motion_matrix() - r * maps.zz)
    return AffineStep(m.T.copy(), (-dt * r * maps.zw).T.copy(), -dt * r[:, 0] * maps.z0)


def conditional_mode(fe, free) -> AffineStep:
    """Replace the ``free`` latents by their exact minimiser given all other latents and inputs."""
    _require_affine(fe, "conditional_mode")
    lay = fe.layout
    for name in free:
        if name not in lay.z_slices:
            raise DataError(
                f"conditional_mode: '{name}' is not a latent of graph '{fe.graph.name}' ({lay.latent_names})"
            )
    idx = np.concatenate([np.arange(lay.nz)[lay.z_slices[n]] for n in free])
    rest = np.setdiff1d(np.arange(lay.nz), idx)
    h_ff = fe.maps.zz[np.ix_(idx, idx)]
    from ._nonlinear import undetermined_rows  # scale-aware: judged after Jacobi scaling

    if undetermined_rows(h_ff).size:
        raise IndeterminateError(
            f"graph '{fe.graph.name}': {free} are not determined by the factors when the other "
            "latents are held; "
            "add a factor on each"
        )
    inv = np.linalg.inv(h_ff)
    m = np.eye(lay.nz)
    m[idx] = 0.0
    m[np.ix_(idx, rest)] = -inv @ fe.maps.zz[np.ix_(idx, rest)]
    n = np.zeros((lay.nz, lay.nw))
    n[idx] = -inv @ fe.maps.zw[idx]
    n0 = np.zeros(lay.nz)
    n0[idx] = -inv @ fe.maps.z0[idx]
    return AffineStep(m.T.copy(), n.T.copy(), n0)


def descend(fe: Any, z: np.ndarray, w: np.ndarray, rate: Any, dt: float, steps: int) -> np.ndarray:
    _check_dt(dt)
    if not isinstance(steps, (int, np.integer)) or steps < 0:
        raise DataError(f"steps must be a non-negative integer, got {steps!r}")
    shape = np.broadcast_shapes(z.shape[:-1], w.shape[:-1]) + (fe.layout.nz,)
    z = np.broadcast_to(z, shape).copy()
    bound = 1e8 * (1.0 + np.max(np.abs(z), initial=0.0) + np.max(np.abs(w), initial=0.0))
    with np.errstate(all="ignore"):
        if fe.is_sparse:
            z = _sparse_descend(fe, z, w, rate, dt, steps, bound)
        elif fe.is_affine:
            step = descent_step(fe, rate, dt)
            check_stable_step(fe, step, rate, dt)
            forcing = w @ step.NT + step.n0  # the data are fixed during one descend call
            for i in range(steps):
                z = z @ step.MT + forcing
                if (i + 1) % _CHECK_EVERY == 0:
                    check_bounded(fe, z, bound, rate, dt, i + 1)
        else:
            z = _nonlinear_descend(fe, z, w, rate, dt, steps, bound)
    check_bounded(fe, z, bound, rate, dt, steps)
    return z


def _nonlinear_descend(fe, z, w, rate, dt, steps, bound):
    """The flow relinearised every step, watched for growth (see :class:`GrowthWatch`)."""
    r = fe.layout.rate_vector(rate)
    d = fe.layout.motion_matrix()
    watch = GrowthWatch(fe, rate, dt, z, w)
    for i in range(steps):
        gz, _ = fe._gradient(z, w)
        change = dt * (z @ d.T - r * gz)
        z = z + change
        watch.check(change, z, i + 1)  # every step: one max beside a relinearisation
        if (i + 1) % _CHECK_EVERY == 0:
            check_bounded(fe, z, bound, rate, dt, i + 1)
    return z


class GrowthWatch:
    """Divergence of a nonlinear descent, caught by growth rather than by overflow.

    A stable flow's steps shrink or stay level; once a step is GROWTH_LIMIT times the first
    (or than the belief's own scale, when the first step was zero), still growing, and F has
    risen above its starting value (a flow leaving a saddle grows its steps too, but lowers F),
    the descent is diverging, and the latent whose entry moved most is named."""

    def __init__(self, fe, rate, dt, z0, w):
        self.fe, self.rate, self.dt, self.w = fe, rate, dt, w
        self.f0 = np.asarray(fe._value(z0, w))
        self.first: float | None = None
        self.last = 0.0

    def check(self, change: np.ndarray, z: np.ndarray, step: int) -> None:
        size = float(np.max(np.abs(change), initial=0.0))
        if self.first is None:
            self.first = max(size, 1e-9 * (1.0 + float(np.max(np.abs(z), initial=0.0))))
        growing = size > GROWTH_LIMIT * self.first and size > self.last
        self.last = size
        if not growing or not np.any(np.asarray(self.fe._value(z, self.w)) > self.f0):
            return
        entry = int(np.argmax(np.max(np.abs(change.reshape(-1, change.shape[-1])), axis=0)))
        raise DivergenceError(
            f"descent diverged at step {step}: latent '{self.fe.layout.slot_label(entry)}' moves "
            f"{size / self.first:.3g} times as far per step as at the start and still more each check "
            f"(rate={self.rate!r}, dt={self.dt!r}). Use a smaller rate or dt: dt * rate * (largest "
            "curvature of F) must stay below 2"
        )


def _sparse_descend(fe, z, w, rate, dt, steps, bound):
    """The same flow with sparse mat-vecs: dF/dz = H z + g0 (affine) or relinearised each step."""
    from ._sparse import apply

    r = fe.layout.rate_vector(rate)
    d = fe.layout.motion_matrix(sparse=True)
    hessian, forcing = fe.gradient_step_parts(w) if fe.is_affine else (None, None)
    watch = GrowthWatch(fe, rate, dt, z, w)
    for i in range(steps):
        gz = apply(hessian, z) + forcing if fe.is_affine else fe._gradient(z, w)[0]
        change = dt * (apply(d, z) - r * gz)
        z = z + change
        if not fe.is_affine or i == 0 or (i + 1) % _CHECK_EVERY == 0:
            watch.check(change, z, i + 1)
        if (i + 1) % _CHECK_EVERY == 0:
            check_bounded(fe, z, bound, rate, dt, i + 1)
    return z


def _check_dt(dt):
    if not isinstance(dt, (int, float, np.integer, np.floating)) or isinstance(dt, bool):
        raise DataError(f"dt must be a positive number, got {dt!r}")
    if not np.isfinite(dt) or dt <= 0:
        raise DataError(f"dt must be a positive number, got {dt!r}")


def _require_affine(fe, what):
    if not fe.is_affine:
        raise DataError(
            f"{what}: graph '{fe.graph.name}' has nonlinear means, so its steps are not fixed maps; "
            "use descend() or mode(), which relinearise"
        )


def check_bounded(fe: Any, z: np.ndarray, bound: float, rate: Any, dt: float, step: int) -> None:
    """Raise DivergenceError, naming the latent, once beliefs are NaN, inf or beyond ``bound``."""
    bad = ~np.isfinite(z) | (np.abs(z) > bound)
    if not bad.any():
        return
    worst = {name: int(bad[..., sl].sum()) for name, sl in fe.layout.z_slices.items()}
    name = max(worst, key=lambda k: worst[k])
    raise DivergenceError(
        f"descent diverged at step {step}: latent '{name}' grew without bound or became NaN "
        f"(rate={rate!r}, dt={dt!r}). Use a smaller rate or dt: for stability, dt * rate * "
        f"(largest curvature of F) must stay below 2"
    )
