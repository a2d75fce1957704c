"""Gradient flow on the free energy, mu <- mu + dt (D mu - rate dF/dmu), and the affine
steps a controller composes into one tick (a descent step, then a conditional mode)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._errors import DataError, DivergenceError, IndeterminateError

_CHECK_EVERY = 50  # steps between finiteness checks: cheap, and early enough to name the culprit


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
    if np.linalg.matrix_rank(h_ff) < len(idx):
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
            forcing = w @ step.NT + step.n0  # the data are fixed during one descend call
            for i in range(steps):
                z = z @ step.MT + forcing
                if (i + 1) % _CHECK_EVERY == 0:
                    check_bounded(fe, z, bound, rate, dt, i + 1)
        else:
            r = fe.layout.rate_vector(rate)
            d = fe.layout.motion_matrix()
            for i in range(steps):
                gz, _ = fe._gradient(z, w)
                z = z + dt * (z @ d.T - r * gz)
                if (i + 1) % _CHECK_EVERY == 0:
                    check_bounded(fe, z, bound, rate, dt, i + 1)
    check_bounded(fe, z, bound, rate, dt, steps)
    return z


def _sparse_descend(fe, z, w, rate, dt, steps, bound):
    """The same flow with sparse mat-vecs: dF/dz = H z + g0 (affine) or relinearised each step."""
    from ._sparse import apply

    r = fe.layout.rate_vector(rate)
    d = fe.layout.motion_matrix(sparse=True)
    hessian, forcing = fe.gradient_step_parts(w) if fe.is_affine else (None, None)
    for i in range(steps):
        gz = apply(hessian, z) + forcing if fe.is_affine else fe._gradient(z, w)[0]
        z = z + dt * (apply(d, z) - r * gz)
        if (i + 1) % _CHECK_EVERY == 0:
            check_bounded(fe, z, bound, rate, dt, i + 1)
    return z


def _check_dt(dt):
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
