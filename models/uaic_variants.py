"""The u-AIC's two variants as small strategy objects (see models/uaic.py's docstring).

Each answers the questions on which the variants differ, so :class:`~.uaic.UAIC` has no
``if variant ==`` branch:

- **paper**: x = [q, q'] is one latent with one prior p(x) = N(x_hat, [sigma_x0, sigma_x1]);
  x_hat = [[I, I dt], [0, I]] mu_x is linear in the beliefs, so it is folded into the tick's map;
  the action is the mode of p(u|x) at the updated belief; the integral is clamped both ways.
- **matlab** (the authors' 2-DOF script): mu with two generalised orders, a prior per order
  (so the script's cross term can take the position prior's gradient alone); x_hat is last
  tick's belief, carried as an input; the action is the mode at the tick-k belief; the integral
  is clamped from above only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

import factorgraph_ai as fgai
from factorgraph_ai import AffineStep, DataError, Expr

from ._controller import per_joint

#: The paper variant's reading of its prediction step unless told (docs/reproduction.md)
DEFAULT_PREDICTION = "predict-correct"

__all__ = ["DEFAULT_PREDICTION", "UAICVariant", "PAPER", "MATLAB", "VARIANTS", "variant_named"]


@dataclass(frozen=True)
class UAICVariant(ABC):
    """What a u-AIC variant decides. Subclasses fill in the graph and the tick's composition."""

    name: str
    graph_title: str
    #: the latent that holds the state belief
    state_name: str
    #: x_hat is linear in the beliefs and folded into the tick's map (else written each tick)
    folds_prediction: bool
    #: x_hat is last tick's state belief, carried as extra state of the recursion
    carries_previous_state: bool
    #: integral clamp of the fused tick: 2 both ways, 1 from above only (models/_tick.py)
    clamp_mode: int

    @abstractmethod
    def declare_state(self, g: fgai.FactorGraph, n: int) -> tuple[Expr, Expr, Expr]:
        """The state latent and its position and velocity parts."""
        ...

    @abstractmethod
    def add_state_prior(
        self, g: fgai.FactorGraph, state: tuple[Expr, Expr, Expr], x_hat: Expr, s0: ArrayLike, s1: ArrayLike
    ) -> None:
        """The prior from the prediction x_hat."""

    @abstractmethod
    def state_slices(self, layout: Any, n: int) -> tuple[slice, slice]:
        """Where q and q' sit in the packed beliefs z."""
        ...

    @abstractmethod
    def state_rates(self, kappa_mu: np.ndarray) -> np.ndarray:
        """The descent rates of the state latent's entries."""
        ...

    @abstractmethod
    def mode_tick(self, mode_u: AffineStep, descent: AffineStep) -> AffineStep:
        """The tick of ``action="mode"``: where the action's mode is taken."""
        ...

    def prediction(self, setting: str | None) -> str | None:
        """How the prediction step is read (``prediction=`` applies to the paper variant only)."""
        if setting is not None:
            raise DataError(
                f"prediction={setting!r} applies to variant='paper' only; the {self.name} variant's "
                "prior is last tick's belief"
            )
        return None


class _Paper(UAICVariant):
    def declare_state(self, g: fgai.FactorGraph, n: int) -> tuple[Expr, Expr, Expr]:
        x = g.latent("x", 2 * n)
        return x, x[:n], x[n:]

    def add_state_prior(
        self, g: fgai.FactorGraph, state: tuple[Expr, Expr, Expr], x_hat: Expr, s0: ArrayLike, s1: ArrayLike
    ) -> None:
        x, q, _ = state
        n = q.dim
        variance = np.concatenate([per_joint(s0, n, "sigma_x0"), per_joint(s1, n, "sigma_x1")])
        g.gaussian(x, mean=x_hat, variance=variance, name="p(x)")

    def state_slices(self, layout: Any, n: int) -> tuple[slice, slice]:
        x = layout.z_slices["x"]
        return slice(x.start, x.start + n), slice(x.start + n, x.stop)

    def state_rates(self, kappa_mu: np.ndarray) -> np.ndarray:
        return np.tile(kappa_mu, 2)

    def mode_tick(self, mode_u: AffineStep, descent: AffineStep) -> AffineStep:
        return mode_u.then(descent).then(mode_u)  # the paper acts on the updated belief

    def prediction(self, setting: str | None) -> str | None:
        return DEFAULT_PREDICTION if setting is None else setting


class _Matlab(UAICVariant):
    def declare_state(self, g: fgai.FactorGraph, n: int) -> tuple[Expr, Expr, Expr]:
        mu = g.latent("mu", n, orders=2)
        return mu, mu, mu.d(1)

    def add_state_prior(
        self, g: fgai.FactorGraph, state: tuple[Expr, Expr, Expr], x_hat: Expr, s0: ArrayLike, s1: ArrayLike
    ) -> None:
        _, q, dq = state
        n = q.dim
        g.gaussian(q, mean=x_hat[:n], variance=s0, name="p(mu)")
        g.gaussian(dq, mean=x_hat[n:], variance=s1, name="p(mu')")

    def state_slices(self, layout: Any, n: int) -> tuple[slice, slice]:
        return layout.slot_slices[("mu", 0)], layout.slot_slices[("mu", 1)]

    def state_rates(self, kappa_mu: np.ndarray) -> np.ndarray:
        return kappa_mu

    def mode_tick(self, mode_u: AffineStep, descent: AffineStep) -> AffineStep:
        return mode_u.then(descent)  # the script acts on the tick-k belief


PAPER: UAICVariant = _Paper("paper", "u-AIC", "x", True, False, 2)
MATLAB: UAICVariant = _Matlab("matlab", "u-AIC (MATLAB variant)", "mu", False, True, 1)
VARIANTS = {v.name: v for v in (PAPER, MATLAB)}


def variant_named(name: str) -> UAICVariant:
    """The variant called ``name``, or a DataError listing the variants."""
    if name not in VARIANTS:
        raise DataError(f"variant must be one of {tuple(VARIANTS)}, got {name!r}")
    return VARIANTS[name]
