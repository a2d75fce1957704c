"""A fixed-lag smoother: a one-step template compiled once and slid along time.

The window holds the newest ``lag + 1`` ticks' window nodes as blocks r_0 (oldest) ..
r_{n-1} (newest). Older ticks are marginalised into a Gaussian prior on r_0 (the Schur
complement of everything before it), so each update costs the same at tick 10 and at
tick 10^6. Per tick:

- affine templates (every mean affine): the template's H is fixed and its linear term is
  affine in the tick's inputs, read once (see _window). A tick is one information-filter
  step of the block chain (see _chain), whose forward pass is kept for the window; a
  smoothed mean or covariance ``lag=k`` ticks back is a backward pass of k steps, done when
  asked. No iteration: the result is exact.
- templates with ``Nonlinear`` means: Gauss-Newton over the whole window, every tick's
  factors relinearised at the current estimate, until the largest step is below ``tol``
  or ``iterations`` steps were taken. The oldest tick leaves when the new one arrives, its
  factors linearised at the last solution, as in GTSAM's IncrementalFixedLagSmoother
  (see _relinearise).

The first tick has no previous tick: its factors that touch carried-in nodes (dynamics)
are left out, and ``prior`` is the belief about its window nodes before its data.
"""

from __future__ import annotations

import numpy as np

from . import checks
from ._chain import AFFINE_TICK, ChainBuffers
from ._dense_window import DenseWindow
from ._errors import DataError, ModelError
from ._extras import Extra
from ._graph import FactorGraph
from ._noise import parse_noise
from ._window import StepTemplate, vector

_OWNER = "FixedLagSmoother"


class FixedLagSmoother:
    """Online smoothing with a one-step template (see the module docstring and docs/online.md).

    ``step``: the template FactorGraph; ``carry``: carried-in node -> node of the previous
    tick, e.g. ``{"x_prev": "x"}``; ``prior``: window node -> (mean [size], covariance
    [size, size]) of the first tick; ``lag``: ticks kept behind the newest (0: a filter);
    ``iterations`` and ``tol``: Gauss-Newton's maximum steps per tick and its stopping step
    (largest entry change) for nonlinear templates (``iterations=1``: one step per tick).
    """

    def __init__(
        self,
        step: FactorGraph,
        carry: dict,
        prior: dict,
        lag: int,
        iterations: int = 20,
        tol: float = 1e-10,
    ):
        self.template = t = StepTemplate(step, carry, _OWNER)
        self.lag = _count("lag", lag, 0)
        self.iterations = _count("iterations", iterations, 1)
        self.tol = positive_tolerance(tol, _OWNER)
        self._prior = prior_information(t, prior)
        self._m = self._prior  # the window's prior on its oldest block (Gauss-Newton path)
        self._frozen: np.ndarray | None = None  # the oldest block's linearisation point
        self._dense: DenseWindow | None = None  # affine: the window while it is not a chain
        self.ticks = 0  # ticks committed
        self.iterations_used = 0  # Gauss-Newton steps of the last update
        self.converged = True
        self._n = 0  # blocks in the window
        cap = self.lag + 2
        self._bufs = _buffers(cap, t.nr)
        self._newest = (np.zeros(t.nr), np.zeros((t.nr, t.nr)))  # affine: the newest mean, covariance
        self._r, self._w = np.zeros((cap, t.nr)), np.zeros((cap, t.nw))
        self._extras: list[Extra] = []
        self._cache: tuple[int, np.ndarray, np.ndarray] | None = None
        if t.is_affine:
            self._steady = _AffineTerms(t)
            self._steady.check(self._prior[0])

    # -- updating ---------------------------------------------------------------------------
    def update(self, data: dict, extra: FactorGraph | None = None) -> None:
        """Add one tick with its inputs ``data`` (the template's, and an extra fragment's);
        ``extra`` is a FactorGraph of factors for this tick on window nodes (see _extras).
        A refused update (missing or non-finite data, a bad fragment) changes nothing."""
        t = self.template
        w = t.pack_inputs(data, f"{_OWNER}.update")
        frag = None
        if extra is not None:
            frag = Extra(extra, t, self.ticks, min(self._n + 1, self.lag + 1))
            frag.read_inputs(data)
        known = {b.name for b in t.w_blocks} | (frag.input_names() if frag else set())
        unknown = sorted(set(data) - known)
        if unknown:
            raise DataError(f"{_OWNER}.update: data have unknown key(s) {unknown}; inputs: {sorted(known)}")
        if frag is not None:
            _check_fragment(t, frag)
        if t.is_affine:
            self._update_affine(w, frag)
        else:
            self._update_gauss_newton(w, frag)
        self.ticks += 1
        self._cache = None

    def _update_affine(self, w: np.ndarray, frag: Extra | None) -> None:
        if self._dense is not None or (frag is not None and frag.span > 1):
            self._update_dense(w, frag)
            return
        b, p, terms = self._bufs, self._n, self._steady
        if self.ticks == 0:
            lam, eta = self._prior
            i = b.start
            b.hd[i], b.gd[i] = terms.own_h + lam, terms.own_q(w) - eta
            b.lf[i], b.ef[i] = b.hd[i], -b.gd[i]
            self._refresh_newest(1)
        else:
            b.room(p)
            AFFINE_TICK(b.mats, b.vecs, b.start + p, terms.consts, terms.gmap, terms.g0, w, *self._newest)
        self._n = p + 1
        if frag is not None:
            self._fold_affine(frag)
        if self._n > self.lag + 1:
            b.shift(self._n)
            self._n -= 1

    def _update_dense(self, w: np.ndarray, frag: Extra | None) -> None:
        """A tick while the window is not a chain (see _dense_window)."""
        terms, nr = self._steady, self.template.nr
        if self._dense is None:
            self._dense = DenseWindow(self._bufs, self._n, nr)
        dense = self._dense
        gu, gd = np.split(terms.gmap @ w + terms.g0, 2)
        dense.add_tick(terms.hu, terms.ho, terms.hd, gu, gd)
        self._n += 1
        if frag is not None:
            positions = [self._n - 1 - (self.ticks - tick) for tick in frag.ticks]
            dense.add(positions, *frag.quadratic(np.zeros(len(frag.ticks) * nr)))
        if self._n > self.lag + 1:
            dense.marginalise_oldest()
            self._n -= 1
        if dense.is_chain():  # the loop has left the window: back to the chain
            dense.to_chain(self._bufs)
            self._dense = None
            self._refresh_newest(self._n)

    def _refresh_newest(self, n: int) -> None:
        cov = np.linalg.inv(self._bufs.view("lf", n)[n - 1])
        self._newest[1][:] = 0.5 * (cov + cov.T)
        self._newest[0][:] = self._newest[1] @ self._bufs.view("ef", n)[n - 1]

    def _fold_affine(self, frag: Extra) -> None:
        """Add an affine fragment's terms to its blocks and redo the forward pass from there."""
        b, nr, n = self._bufs, self.template.nr, self._n
        hd, ho, hu, gd, gu, lf, ef = (b.view(name, n) for name in ("hd", "ho", "hu", "gd", "gu", "lf", "ef"))
        first = n - 1 - (self.ticks - frag.ticks[0])
        h, q = frag.quadratic(np.zeros(len(frag.ticks) * nr))
        if len(frag.ticks) == 1:
            hd[first] += h
            gd[first] += q
            if first == 0:
                lf[0] += h
                ef[0] -= q
            start = max(first - 1, 0)
        else:
            last = first + 1
            hu[last] += h[:nr, :nr]
            ho[last] += h[:nr, nr:]
            hd[last] += h[nr:, nr:]
            gu[last] += q[:nr]
            gd[last] += q[nr:]
            start = first
        if b.forward(n, start) >= 0:
            raise ModelError(f"{_OWNER}: the window became undetermined after fragment '{frag.name}'")
        self._refresh_newest(n)

    def _update_gauss_newton(self, w: np.ndarray, frag: Extra | None) -> None:
        from ._relinearise import gauss_newton_tick

        gauss_newton_tick(self, w, frag)

    # -- reading ----------------------------------------------------------------------------
    @property
    def window(self) -> int:
        """Ticks in the window (lag + 1 once that many were added)."""
        return self._n

    def mean(self, name: str, lag: int = 0) -> np.ndarray:
        """The smoothed mean of window node ``name`` ``lag`` ticks before the newest ([size])."""
        block = self.template.window_block(name)
        position = self._position(lag)
        if position == self._n - 1 and self.template.is_affine and self._dense is None:
            return self._newest[0][block.slice].copy()
        means, _ = self._smoothed(position)
        return means[position, block.slice].copy()

    def covariance(self, name: str, lag: int = 0) -> np.ndarray:
        """The smoothed marginal covariance of ``name`` ``lag`` ticks back ([size, size])."""
        block = self.template.window_block(name)
        position = self._position(lag)
        if position == self._n - 1 and self.template.is_affine and self._dense is None:
            return self._newest[1][block.slice, block.slice].copy()
        _, covs = self._smoothed(position)
        return covs[position][block.slice, block.slice].copy()

    def _position(self, lag) -> int:
        if self._n == 0:
            raise DataError(f"{_OWNER}: no tick yet; call update() first")
        if isinstance(lag, bool) or not isinstance(lag, (int, np.integer)):
            raise ModelError(f"{_OWNER}: lag must be a whole number of ticks back (0 = newest), got {lag!r}")
        if not 0 <= lag < self._n:
            raise ModelError(
                f"{_OWNER}: lag={lag!r} is outside the window; it holds {self._n} tick(s), "
                f"lags 0..{self._n - 1}"
            )
        return self._n - 1 - int(lag)

    def _smoothed(self, stop: int) -> tuple[np.ndarray, np.ndarray]:
        if self._cache is None or self._cache[0] > stop:
            if self._dense is not None:
                means, covs = self._dense.solve()
                self._cache = (0, means, covs)
                return means, covs
            means, covs = self._bufs.backward(self._n, stop)
            if not self.template.is_affine:
                means = self._r[: self._n].copy()  # Gauss-Newton's estimate, not one more step
            self._cache = (stop, means, covs)
        return self._cache[1], self._cache[2]


class _AffineTerms:
    """An affine template's fixed chain terms: H blocks once, linear terms per tick's inputs."""

    def __init__(self, t: StepTemplate):
        nr, nc = t.nr, t.nc
        self.t = t
        own, link = t.own, t.link
        self.own_h = own.H[nc:, nc:].copy() if own else np.zeros((nr, nr))
        self._own_g = np.ascontiguousarray(own.G[nc:]) if own else np.zeros((nr, t.nw))
        self._own_g0 = own.g0[nc:] if own else np.zeros(nr)
        if link is not None:
            h2, g2 = t.to_pair(link.H, link.G.T)
            _, q0 = t.to_pair(link.H, link.g0)
        else:
            h2, g2, q0 = np.zeros((2 * nr, 2 * nr)), np.zeros((t.nw, 2 * nr)), np.zeros(2 * nr)
        self.hu, self.ho = h2[:nr, :nr].copy(), h2[:nr, nr:].copy()
        self.hd = h2[nr:, nr:] + self.own_h
        # the linear terms [gu; gd] of a later tick: gmap w + g0 (link part, plus own on gd)
        self.gmap = np.ascontiguousarray(g2.T)
        self.gmap[nr:] += self._own_g
        self.g0 = q0.copy()
        self.g0[nr:] += self._own_g0
        self.consts = np.stack([self.hu, self.ho, self.hd])

    def own_q(self, w: np.ndarray) -> np.ndarray:
        return self._own_g @ w + self._own_g0

    def check(self, prior_lambda: np.ndarray) -> None:
        self.t.check_determined(
            self.own_h + prior_lambda, "at the first tick (its own factors and the prior)"
        )
        self.t.check_determined(self.hd, "at a later tick, given the previous one")


def _check_fragment(t: StepTemplate, frag: Extra) -> None:
    if t.is_affine and not frag.part.is_affine:
        raise ModelError(
            f"{_OWNER}.update: fragment '{frag.name}' has nonlinear means but the template is affine; "
            "the affine smoother folds fragments in exactly, so give an affine fragment"
        )
    if not t.is_affine and frag.span > 1:
        raise ModelError(
            f"{_OWNER}.update: fragment '{frag.name}' joins ticks {frag.span} apart; on a nonlinear "
            "template a fragment may touch one tick or two neighbouring ticks of the window"
        )


def prior_information(t: StepTemplate, prior) -> tuple[np.ndarray, np.ndarray]:
    """(Lambda [nr, nr], eta [nr]) of ``{node: (mean, covariance)}`` on window nodes."""
    if not isinstance(prior, dict):
        raise ModelError(
            f"{_OWNER}: prior must be a dict {{node: (mean, covariance)}}, got {type(prior).__name__}"
        )
    lam, eta = np.zeros((t.nr, t.nr)), np.zeros(t.nr)
    for name, value in prior.items():
        block = t.window_block(name)
        if not (isinstance(value, (tuple, list)) and len(value) == 2):
            raise ModelError(f"{_OWNER}: prior['{name}'] must be a pair (mean, covariance)")
        mean = vector(value[0], block.size, f"{_OWNER}: prior['{name}'] mean")
        precision = parse_noise(f"prior on '{name}'", block.size, "covariance", value[1]).precision
        lam[block.slice, block.slice] = precision
        eta[block.slice] = precision @ mean
    return lam, eta


def positive_tolerance(tol, owner: str) -> float:
    """A finite number > 0 (not a bool), else a ModelError naming ``owner``'s tol."""
    return checks.number(tol, f"{owner}: tol", 0.0, low_open=True, error=ModelError)


def _buffers(capacity: int, nr: int) -> ChainBuffers:
    """The window's buffers (2 capacity blocks of nr x nr), or a ModelError naming the lag when
    they do not fit in memory (a lag of 10^9 asks for hundreds of GiB up front)."""
    try:
        return ChainBuffers(capacity, nr)
    except MemoryError:
        raise ModelError(
            f"{_OWNER}: lag={capacity - 2} needs {2 * capacity} window blocks of {nr}x{nr} held "
            "at once, more memory than there is; choose a smaller lag"
        ) from None


def _count(what: str, value, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise ModelError(f"{_OWNER}: {what} must be an integer >= {least}, got {value!r}")
    return int(value)
