"""A receding horizon: the fixed-lag machinery run forward in time.

A template of one future step (the previous state carried in, the step's action and
state, dynamics, goal and cost factors) is chained ``horizon`` times from a clamped
initial state and solved as one block chain (see _chain): exactly in one pass for an
affine template, by Gauss-Newton warm-started from the last plan (shifted one tick) for a
nonlinear one. ``plan()`` returns the first action and the planned trajectory; calling it
every tick with the newest state is model-predictive control on the factor graph.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._chain import ChainBuffers
from ._errors import DataError, DimensionError, ModelError
from ._fixed_lag import positive_tolerance
from ._graph import FactorGraph
from ._relinearise import linearise
from ._window import StepTemplate, vector
from .values import float_array

_OWNER = "RecedingHorizon"


@dataclass(frozen=True)
class Plan:
    """One solve of a receding horizon.

    ``action``: the first step's ``action`` node [size] (None when no action was named);
    ``trajectory``: window node -> [horizon, size], step 1 first (step 1's action acts on
    the initial state); ``iterations``: Gauss-Newton steps taken (1 for affine templates);
    ``converged``: whether the last step was below the tolerance."""

    action: np.ndarray | None
    trajectory: dict
    iterations: int
    converged: bool


class RecedingHorizon:
    """Plan ``horizon`` steps of a one-step template ahead of a given state (see docs/online.md).

    ``step``: the template FactorGraph; ``carry``: carried-in node -> node of the previous
    step, e.g. ``{"x_prev": "x"}``; ``action``: the window node returned as ``Plan.action``;
    ``iterations``, ``tol``: Gauss-Newton's maximum steps per plan and stopping step for
    nonlinear templates.
    """

    def __init__(
        self,
        step: FactorGraph,
        carry: dict,
        horizon: int,
        action: str | None = None,
        iterations: int = 20,
        tol: float = 1e-10,
    ):
        self.template = t = StepTemplate(step, carry, _OWNER)
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ModelError(f"{_OWNER}: horizon must be an integer >= 1, got {horizon!r}")
        if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
            raise ModelError(f"{_OWNER}: iterations must be an integer >= 1, got {iterations!r}")
        self.horizon, self.iterations = int(horizon), int(iterations)
        self.tol = positive_tolerance(tol, _OWNER)
        self.action = None if action is None else t.window_block(action).name
        self._last: np.ndarray | None = None  # the last plan's blocks [horizon, nr]
        if t.is_affine:
            point = np.zeros((1, t.n))
            t.check_determined(_diagonal(t, point, np.zeros((1, t.nw))), "at a step, given the previous one")

    def reset(self) -> None:
        """Forget the last plan (the next nonlinear solve starts from zeros)."""
        self._last = None

    def plan(self, initial, given: dict | None = None) -> Plan:
        """Solve the horizon from ``initial`` (carried-in node -> value, or one array when one
        node is carried) with per-step inputs ``given`` (name -> [dim] for every step, or
        [horizon, dim] step by step). Nothing is kept when the input is refused."""
        t = self.template
        c0 = self._initial(initial)
        w = self._inputs({} if given is None else given)
        r = self._warm_start(c0)
        bufs = ChainBuffers(self.horizon, t.nr)
        zero_prior = (np.zeros((t.nr, t.nr)), np.zeros(t.nr))
        iterations, converged = 0, False
        while iterations < self.iterations and not converged:
            linearise(t, bufs, r, w, [], 0, zero_prior)
            _clamp_first(t, bufs, r[0], w[0], c0)
            if bufs.forward(self.horizon, 0) >= 0:
                t.check_determined(bufs.view("lf", 1)[0], "over the horizon")
            means, _ = bufs.backward(self.horizon, 0)
            if not np.all(np.isfinite(means)):
                raise DataError(f"{_OWNER}: the plan left the finite numbers; check the template's scales")
            converged = t.is_affine or float(np.max(np.abs(means - r))) <= self.tol
            r, iterations = means, iterations + 1
        self._last = r
        trajectory = {b.name: r[:, b.slice].copy() for b in t.r_blocks}
        action = None if self.action is None else trajectory[self.action][0].copy()
        return Plan(action, trajectory, iterations, converged)

    def _initial(self, initial) -> np.ndarray:
        t = self.template
        if not isinstance(initial, dict):
            if len(t.c_blocks) != 1:
                raise DataError(f"{_OWNER}.plan: give initial as a dict over {list(t.carry)}")
            initial = {t.c_blocks[0].name: initial}
        missing = [b.name for b in t.c_blocks if b.name not in initial]
        if missing or set(initial) - set(t.carry):
            raise DataError(f"{_OWNER}.plan: initial needs exactly the carried-in node(s) {list(t.carry)}")
        return np.concatenate(
            [vector(initial[b.name], b.size, f"{_OWNER}.plan: initial['{b.name}']") for b in t.c_blocks]
        )

    def _inputs(self, given: dict) -> np.ndarray:
        t, h = self.template, self.horizon
        if not isinstance(given, dict):
            raise DataError(f"{_OWNER}.plan: given must be a dict from input name to array")
        unknown = sorted(set(given) - {b.name for b in t.w_blocks})
        if unknown:
            raise DataError(
                f"{_OWNER}.plan: unknown input(s) {unknown}; inputs: {[b.name for b in t.w_blocks]}"
            )
        w = np.zeros((h, t.nw))
        for b in t.w_blocks:
            if b.name not in given:
                raise DataError(f"{_OWNER}.plan: given misses input '{b.name}'")
            arr = float_array(given[b.name], f"{_OWNER}.plan: given['{b.name}']")
            if arr.shape not in ((b.size,), (h, b.size)) and not (arr.ndim == 0 and b.size == 1):
                raise DimensionError(
                    f"{_OWNER}.plan: given['{b.name}'] has shape {arr.shape}; "
                    f"expected [{b.size}] or [{h}, {b.size}]"
                )
            if not np.isfinite(arr).all():
                raise DataError(f"{_OWNER}.plan: given['{b.name}'] contains NaN or inf")
            w[:, b.slice] = arr.reshape(-1, b.size) if arr.ndim else arr
        return w

    def _warm_start(self, c0: np.ndarray) -> np.ndarray:
        """The last plan shifted one step (its last step repeated), or the initial state."""
        t = self.template
        if self._last is not None:
            return np.vstack([self._last[1:], self._last[-1:]])
        r = np.zeros((self.horizon, t.nr))
        r[:, t.select] = c0
        return r


def _clamp_first(t: StepTemplate, bufs: ChainBuffers, r0, w0, c0) -> None:
    """Add step 1's link factors with its carried-in entries held at the initial state."""
    if t.link is None:
        return
    nc = t.nc
    h, q = t.link.quadratic(np.concatenate([c0, r0])[None], w0[None])
    hd, gd, lf, ef = (bufs.view(name, 1) for name in ("hd", "gd", "lf", "ef"))
    hd[0] += h[0, nc:, nc:]
    gd[0] += q[0, nc:] + h[0, nc:, :nc] @ c0
    lf[0], ef[0] = hd[0], -gd[0]


def _diagonal(t: StepTemplate, z, w) -> np.ndarray:
    """The Hessian block of one step's window nodes (link and own parts) at z."""
    h = np.zeros((t.nr, t.nr))
    for part in (t.link, t.own):
        if part is not None:
            h += part.quadratic(z, w)[0][0, t.nc :, t.nc :]
    return h
