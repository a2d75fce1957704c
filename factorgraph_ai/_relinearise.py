"""Gauss-Newton over a fixed-lag window: every tick's template factors (and the extra
fragments still in the window) relinearised at the current estimate, the block chain
solved exactly (see _chain), repeated until the largest step is below the tolerance.

The window's prior M on its oldest block holds everything marginalised so far; it is a
fixed quadratic, like GTSAM's LinearContainerFactor. When a new tick pushes the oldest
out, the oldest leaves first: the factors that touch it (its own, the next tick's link,
fragments on it) are linearised at the current estimates (the last tick's solution) and
folded into a prior on the next block (a Schur complement); then the new tick is solved.
As in GTSAM's fixed-lag smoothers (iSAM2's marginalizeLeaves, BatchFixedLagSmoother's
enforceConsistency), the block that the prior touches keeps its linearisation point from
then on: its factors are linearised where the prior was formed, so the two stay
consistent, and its estimate moves as point + step. This is what
IncrementalFixedLagSmoother computes when iSAM2 is iterated to convergence each tick.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._chain import ChainBuffers
from ._errors import ConvergenceError, IndeterminateError
from ._extras import Extra
from ._window import StepTemplate

if TYPE_CHECKING:
    from ._fixed_lag import FixedLagSmoother


def gauss_newton_tick(sm: FixedLagSmoother, w: np.ndarray, frag: Extra | None) -> None:
    """One update of a smoother by Gauss-Newton; commits only when it succeeded."""
    t, n = sm.template, sm._n + 1
    first = sm.ticks - (n - 1)  # the absolute tick of block 0
    prior = sm._m if sm.ticks else sm._prior
    r = np.vstack([sm._r[: n - 1], _initial_guess(sm, prior)])
    w_all = np.vstack([sm._w[: n - 1], w[None]])
    extras, frozen = list(sm._extras), sm._frozen
    if n > sm.lag + 1:  # the oldest block leaves first, linearised at the last solution
        bufs = ChainBuffers(n, t.nr)
        link = linearise(t, bufs, _points(r, frozen), w_all, extras, first, prior)
        prior = marginalise(bufs, link, t.nr)
        _check_finite(prior[0], sm.ticks)
        # the next block keeps its point; with lag 0 that is the new tick, which has no
        # solution yet (only a guess), so it is linearised afresh instead
        frozen = r[1].copy() if n > 2 else None
        r, w_all, n, first = r[1:], w_all[1:], n - 1, first + 1
        extras = [e for e in extras if e.ticks[0] >= first]
    extras += [frag] if frag is not None else []
    bufs = ChainBuffers(n, t.nr)
    iterations, converged = 0, False
    while iterations < sm.iterations and not converged:
        linearise(t, bufs, _points(r, frozen), w_all, extras, first, prior)
        means = _solve(t, bufs, n, sm.ticks)
        converged = float(np.max(np.abs(means - r))) <= sm.tol
        r, iterations = means, iterations + 1
    linearise(t, bufs, _points(r, frozen), w_all, extras, first, prior)  # covariances at the solution
    bufs.forward(n, 0)
    sm._r[:n], sm._w[:n], sm._n = r, w_all, n
    sm._extras, sm._m, sm._bufs, sm._frozen = extras, prior, bufs, frozen
    sm.iterations_used, sm.converged = iterations, converged


def _points(r: np.ndarray, frozen: np.ndarray | None) -> np.ndarray:
    """Where each block's factors are linearised: its estimate, except the oldest block's,
    held where it was when the marginal prior was formed (GTSAM's enforceConsistency)."""
    if frozen is None:
        return r
    points = r.copy()
    points[0] = frozen
    return points


def _initial_guess(sm: FixedLagSmoother, prior) -> np.ndarray:
    """The newest block's first estimate: the previous tick's, or the prior's mean."""
    if sm._n:
        return sm._r[sm._n - 1].copy()
    lam, eta = prior
    return np.linalg.pinv(lam) @ eta  # the prior mean on its nodes, zero elsewhere


def _solve(t: StepTemplate, bufs: ChainBuffers, n: int, tick: int) -> np.ndarray:
    failed = bufs.forward(n, 0)
    lf = bufs.view("lf", n)
    if failed >= 0:
        t.check_determined(lf[failed], f"at tick {tick} (window block {failed})")
    try:
        np.linalg.cholesky(lf[n - 1])
    except np.linalg.LinAlgError:
        t.check_determined(lf[n - 1], f"at tick {tick}")
        raise IndeterminateError(
            f"{t.owner}: the window's Hessian is not positive definite at tick {tick}"
        ) from None
    means, _ = bufs.backward(n, 0)
    if not np.all(np.isfinite(means)):
        raise ConvergenceError(
            f"{t.owner}: Gauss-Newton left the finite numbers at tick {tick}; nothing was committed. "
            "Check the data's units or give the template weaker nonlinearities"
        )
    return means


def linearise(t: StepTemplate, bufs: ChainBuffers, r, w, extras, first: int, prior):
    """Fill the chain's terms for blocks r [n, nr] with inputs w [n, nw]; returns the link-only
    diagonal terms (h [n, nr, nr], g [n, nr]) that marginalisation needs apart."""
    n, nr, nc = len(r), t.nr, t.nc
    z = t.pair_coordinates(np.vstack([r[:1], r[:-1]]), r)  # block 0's carried-in entries are unused
    v = {name: bufs.view(name, n) for name in ("hd", "ho", "hu", "gd", "gu", "lf", "ef")}
    for name in ("hd", "ho", "hu", "gd", "gu"):
        v[name][:] = 0.0
    link_h, link_g = np.zeros((n, nr, nr)), np.zeros((n, nr))
    if t.own is not None:
        h, q = t.own.quadratic(z, w)
        v["hd"][:], v["gd"][:] = h[:, nc:, nc:], q[:, nc:]
    if t.link is not None and n > 1:
        h2, q2 = t.to_pair(*t.link.quadratic(z[1:], w[1:]))
        v["hu"][1:], v["ho"][1:], v["gu"][1:] = h2[:, :nr, :nr], h2[:, :nr, nr:], q2[:, :nr]
        link_h[1:], link_g[1:] = h2[:, nr:, nr:], q2[:, nr:]
    for extra in extras:
        _add_extra(v, link_h, link_g, extra, r, extra.ticks[0] - first, nr)
    v["hd"][:] += link_h
    v["gd"][:] += link_g
    v["lf"][0], v["ef"][0] = prior[0] + v["hd"][0], prior[1] - v["gd"][0]
    return link_h, link_g


def _add_extra(v: dict, link_h, link_g, extra: Extra, r, pos: int, nr: int) -> None:
    h, q = extra.quadratic(r[pos : pos + len(extra.ticks)].ravel())
    if len(extra.ticks) == 1:
        v["hd"][pos] += h
        v["gd"][pos] += q
        return
    v["hu"][pos + 1] += h[:nr, :nr]
    v["ho"][pos + 1] += h[:nr, nr:]
    v["gu"][pos + 1] += q[:nr]
    link_h[pos + 1] += h[nr:, nr:]
    link_g[pos + 1] += q[nr:]


def marginalise(bufs: ChainBuffers, link, nr: int) -> tuple[np.ndarray, np.ndarray]:
    """Fold block 0 into a prior on block 1 and shift the window; returns the new prior."""
    link_h, link_g = link
    n = len(link_h)
    v = {name: bufs.view(name, n) for name in ("hd", "ho", "hu", "gd", "gu", "lf", "ef")}
    a_mat = v["lf"][0] + v["hu"][1]
    a_vec = v["ef"][0] - v["gu"][1]
    x = np.linalg.solve(a_mat, np.column_stack([v["ho"][1], a_vec]))
    lam = link_h[1] - v["ho"][1].T @ x[:, :nr]
    lam = 0.5 * (lam + lam.T)
    eta = -link_g[1] - v["ho"][1].T @ x[:, nr]
    own_h, own_g = v["hd"][1] - link_h[1], v["gd"][1] - link_g[1]
    bufs.shift(n)
    bufs.view("lf", n - 1)[0], bufs.view("ef", n - 1)[0] = lam + own_h, eta - own_g
    bufs.forward(n - 1, 0)
    return lam, eta


def _check_finite(lam: np.ndarray, tick: int) -> None:
    if not np.all(np.isfinite(lam)):
        raise ConvergenceError(f"FixedLagSmoother: the marginal prior became non-finite at tick {tick}")
