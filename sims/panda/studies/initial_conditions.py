"""``fgai panda initial-conditions``: "the AIC never converges to the reference trajectory, and
this is independent of the initial conditions". 10 starts off the reference (joints 1-4
offset uniformly in +-0.2 rad, seeded), joint 1's RMSE over t >= 4 s of each controller."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from factorgraph_ai.files import save_figure

from ...claims import Claim, judge
from ..claims import CLAIM_RATIO
from ..controllers import panda_controller
from .base import Study, tracking, tracking_rmse
from .figures import figure

__all__ = ["initial_conditions_study", "initial_conditions_claims", "draw_initial_conditions", "STUDY"]


def _starts(count: int, seed: int) -> np.ndarray:
    """``count`` start offsets [count, 7]: joints 1-4 uniform in +-0.2 rad, the rest 0."""
    offsets = np.zeros((count, 7))
    offsets[:, :4] = np.random.default_rng(seed).uniform(-0.2, 0.2, (count, 4))
    return offsets


def initial_conditions_study(seed: int = 0, quick: bool = False, count: int = 10) -> dict:
    """Joint 1's tracking RMSE (t >= 4 s) of AIC and u-AIC from ``count`` starts (quick: 2)."""
    count = 2 if quick else count
    base = tracking(quick)
    rmse: dict[str, list[float]] = {"AIC": [], "u-AIC": []}
    for offset in _starts(count, seed):
        exp = dataclasses.replace(base, q0=np.asarray(base.q0) + offset)
        for title, name in (("AIC", "aic"), ("u-AIC", "uaic")):
            rmse[title].append(tracking_rmse(panda_controller(name), exp, seed))
    spread = {
        t: dict(min=min(v), max=max(v), mean=float(np.mean(v)), std=float(np.std(v))) for t, v in rmse.items()
    }
    ratios = [a / u for a, u in zip(rmse["AIC"], rmse["u-AIC"])]
    return dict(rmse=rmse, spread=spread, min_ratio=min(ratios), seed=seed, quick=quick, starts=count)


def initial_conditions_claims(r: dict) -> list[Claim]:
    """Holds when, from every start, the AIC's RMSE is at least CLAIM_RATIO times the u-AIC's."""
    a, u = r["spread"]["AIC"], r["spread"]["u-AIC"]
    measured = (
        f"over {r['starts']} starts the AIC's RMSE is {a['mean']:.4g} +- {a['std']:.2g} rad "
        f"({a['min']:.4g} to "
        f"{a['max']:.4g}), the u-AIC's {u['mean']:.3g} +- {u['std']:.2g} rad ({u['min']:.3g} to "
        f"{u['max']:.3g}); "
        f"the smallest AIC / u-AIC ratio is {r['min_ratio']:.3g}"
    )
    return [
        judge(
            STUDY.words,
            r["min_ratio"] >= CLAIM_RATIO,
            measured,
            f"smallest AIC / u-AIC ratio >= {CLAIM_RATIO:g}",
            values=dict(min_ratio=r["min_ratio"]),
        )
    ]


def draw_initial_conditions(result: dict, path: str | os.PathLike) -> Path:
    """Each start's tracking RMSE, one column of points per controller."""
    fig, (ax,) = figure()
    for k, (_title, values) in enumerate(result["rmse"].items()):
        ax.semilogy(np.full(len(values), k) + np.linspace(-0.1, 0.1, len(values)), values, "o")
    ax.set_xticks(range(len(result["rmse"])), list(result["rmse"]))
    ax.set_ylabel("joint-1 tracking RMSE, t >= 4 s [rad]")
    ax.set_title(f"{result['starts']} starts off the reference", fontsize=9)
    return save_figure(fig, path)


STUDY = Study(
    name="initial-conditions",
    help="tracking from 10 starts off the reference: the spread of the RMSE",
    words="the AIC never converges to the reference trajectory, and "
    "this is independent of the initial conditions",
    run=lambda seed, quick: initial_conditions_study(seed, quick),
    claims=initial_conditions_claims,
    draw=draw_initial_conditions,
    caption="Joint 1's tracking RMSE from each start off the reference, one point per start (log axis). "
    "Look for the two clouds staying apart: the AIC's points all far above the u-AIC's, whatever the start.",
    controllers=("aic", "uaic"),
)
