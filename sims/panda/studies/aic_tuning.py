"""``fgai panda aic-tuning``: "a more aggressive tuning of the AIC would result in high
overshoots". Each of kappa_mu, kappa_a, the sensory precisions and the goal-prior precisions
raised 2x and 4x (quick: 4x of kappa_a only), on the interaction run (overshoot of joint 3)
and on tracking (joint 1's RMSE, the reason to tune harder)."""

from __future__ import annotations

from collections.abc import Callable

from factorgraph_ai.models import load_preset

from ...claims import Claim, judge
from ..controllers import panda_controller
from .base import Study, interaction, overshoot, tracking, tracking_rmse
from .figures import two_metric_bars

__all__ = ["aic_tuning_study", "aic_tuning_claims", "STUDY"]


def _aic_tunings(quick: bool) -> dict[str, dict]:
    """Name -> the AIC's keyword changes: each knob 2x and 4x more aggressive."""
    paper = load_preset("AIC", "paper-panda")
    factors = (4.0,) if quick else (2.0, 4.0)
    knobs: dict[str, Callable[[float], dict]] = {
        "kappa_a": lambda f: dict(kappa_a=f * paper["kappa_a"]),
        "kappa_mu": lambda f: dict(kappa_mu=f * paper["kappa_mu"]),
        "sensory precisions": lambda f: dict(sigma_y0=paper["sigma_y0"] / f, sigma_y1=paper["sigma_y1"] / f),
        "goal-prior precisions": lambda f: dict(
            sigma_mu0=paper["sigma_mu0"] / f, sigma_mu1=paper["sigma_mu1"] / f
        ),
    }
    if quick:
        knobs = {"kappa_a": knobs["kappa_a"]}
    tunings: dict[str, dict] = {"paper": {}}
    tunings.update({f"{name} x{f:g}": change(f) for name, change in knobs.items() for f in factors})
    return tunings


def aic_tuning_study(seed: int = 0, quick: bool = False) -> dict:
    """Overshoot (joint 3, interaction) and tracking RMSE (joint 1) of each AIC tuning."""
    track, inter = tracking(quick), interaction(quick)
    rows = {}
    for name, change in _aic_tunings(quick).items():
        rows[name] = dict(
            overshoot_rad=overshoot(panda_controller("aic", **change), inter, seed),
            tracking_rmse=tracking_rmse(panda_controller("aic", **change), track, seed),
        )
    paper = rows["paper"]
    harder = [r for n, r in rows.items() if n != "paper" and r["tracking_rmse"] < paper["tracking_rmse"]]
    holds = bool(harder) and all(r["overshoot_rad"] > paper["overshoot_rad"] for r in harder)
    return dict(rows=rows, seed=seed, quick=quick, holds=holds)


def aic_tuning_claims(r: dict) -> list[Claim]:
    """Holds when every tuning that lowers the tracking RMSE raises the overshoot."""
    paper = r["rows"]["paper"]
    parts = [
        f"{name}: overshoot x{row['overshoot_rad'] / paper['overshoot_rad']:.3g}, "
        f"RMSE x{row['tracking_rmse'] / paper['tracking_rmse']:.3g}"
        for name, row in r["rows"].items()
        if name != "paper"
    ]
    measured = (
        f"against the paper's tuning (overshoot {paper['overshoot_rad']:.3g} rad, RMSE "
        f"{paper['tracking_rmse']:.3g} rad), " + "; ".join(parts)
    )
    return [
        judge(
            STUDY.words,
            bool(r["holds"]),
            measured,
            "every tuning that lowers the tracking RMSE raises the overshoot",
            cause=""
            if r["holds"]
            else "no tuning lowers the tracking RMSE, or one that does lowers the overshoot",
        )
    ]


FIGURE_TITLE = "AIC tunings on the Panda: overshoot after release against tracking error"
STUDY = Study(
    name="aic-tuning",
    help="the AIC's kappa_mu, kappa_a and precisions raised, on interaction and tracking",
    words="a more aggressive tuning of the AIC would result in high overshoots",
    run=lambda seed, quick: aic_tuning_study(seed, quick),
    claims=aic_tuning_claims,
    draw=lambda r, p: two_metric_bars(r, p, "overshoot_rad", "tracking_rmse", FIGURE_TITLE),
    caption="Each AIC tuning (the paper's first): joint 3's overshoot after the interaction's release "
    "(left) and joint 1's tracking RMSE (right); bars from zero. Look for the tunings whose right-hand bar "
    "is "
    "below the paper's: the claim holds when each of them has a taller left-hand bar.",
    controllers=("aic",),
)
