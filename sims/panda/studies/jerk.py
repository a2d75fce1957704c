"""``fgai panda jerk``: "the AIC often exhibits jerky motion; this can be mitigated in the u-AIC
by adding a smoothing prior", against the measured opposite: joint 1's rms jerk in tracking
with and without sensor noise, and the u-AIC's smoothing prior at several variances."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from factorgraph_ai.files import save_figure

from ...claims import Claim, judge
from ..controllers import panda_controller
from ..experiments import tracking_metrics
from ..run import Experiment, run
from .base import Study, tracking
from .figures import bars, figure

__all__ = ["SMOOTHING_SWEEP", "jerk_study", "jerk_claims", "draw_jerk", "STUDY"]

#: The smoothing prior's variances sigma_p swept by :func:`jerk_study` (smaller: smoother).
SMOOTHING_SWEEP = (10.0, 1.0, 0.1, 0.01)


def _jerk_and_rmse(controller: Any, exp: Experiment, seed: int) -> dict:
    m = tracking_metrics(run(controller, exp, seed=seed))
    return dict(rms_jerk=float(m["rms_jerk"][0]), tracking_rmse=float(m["rmse_after_4s"][0]))


def jerk_study(seed: int = 0, quick: bool = False) -> dict:
    """Joint 1's rms jerk and tracking RMSE: AIC and u-AIC with the default noise, with no
    velocity noise, with no noise at all; the u-AIC with each smoothing variance."""
    noise = {
        "default noise": {},
        "no velocity noise": dict(noise_dq=0.0),
        "no sensor noise": dict(noise_q=0.0, noise_dq=0.0),
    }
    if quick:
        del noise["no sensor noise"]
    rows = {}
    for label, change in noise.items():
        exp = tracking(quick, **change)
        for title, name in (("AIC", "aic"), ("u-AIC", "uaic")):
            rows[f"{title}, {label}"] = _jerk_and_rmse(panda_controller(name), exp, seed)
    sweep = SMOOTHING_SWEEP[1:2] if quick else SMOOTHING_SWEEP
    smoothing = [_jerk_and_rmse(panda_controller("uaic", smoothing=s), tracking(quick), seed) for s in sweep]
    return dict(rows=rows, smoothing_sigma_p=list(sweep), smoothing=smoothing, seed=seed, quick=quick)


def jerk_claims(r: dict) -> list[Claim]:
    """The premise (the AIC is the jerkier) judged on this simulation, with its cause."""
    rows = r["rows"]
    a, u = rows["AIC, default noise"]["rms_jerk"], rows["u-AIC, default noise"]["rms_jerk"]
    a0, u0 = rows["AIC, no velocity noise"]["rms_jerk"], rows["u-AIC, no velocity noise"]["rms_jerk"]
    smooth = ", ".join(
        f"sigma_p {s:g}: {row['rms_jerk']:.3g} N m/s (RMSE {row['tracking_rmse']:.3g} rad)"
        for s, row in zip(r["smoothing_sigma_p"], r["smoothing"])
    )
    measured = (
        f"rms jerk AIC {a:.3g}, u-AIC {u:.3g} N m/s; without velocity noise AIC {a0:.3g}, u-AIC {u0:.3g} N "
        "m/s; "
        f"smoothing prior: {smooth} (a small sigma_p lags the loop until it oscillates)"
    )
    cause = (
        "velocity-sensor noise: the u-AIC's mu_u = f* passes Kd times its noisy velocity belief to the "
        "torque "
        "each tick, while the AIC's action integrates (u += -h kappa_a dF/dy) and so filters it; the rest is "
        "the u-AIC tracking the reference at all"
    )
    return [
        judge(
            "the AIC often exhibits jerky motion (premise: the AIC is the jerkier one)",
            a > u,
            measured,
            "AIC rms jerk > u-AIC rms jerk",
            cause="" if a > u else cause,
            values=dict(aic=a, uaic=u),
        )
    ]


def draw_jerk(result: dict, path: str | os.PathLike) -> Path:
    """rms jerk of each run (left) and against the smoothing variance (right)."""
    fig, (a, b) = figure(2, 4.5)
    labels = list(result["rows"])
    bars(a, labels, [result["rows"][n]["rms_jerk"] for n in labels], "rms jerk [N m/s]")
    jerk = [row["rms_jerk"] for row in result["smoothing"]]
    b.loglog(result["smoothing_sigma_p"], jerk, "o-", label="u-AIC + smoothing")
    b.axhline(result["rows"]["u-AIC, default noise"]["rms_jerk"], color="k", lw=1, label="plain u-AIC")
    b.axhline(result["rows"]["AIC, default noise"]["rms_jerk"], color="C1", lw=1, label="AIC")
    b.set_xlabel("smoothing variance sigma_p")
    b.set_ylabel("rms jerk [N m/s]")
    b.legend(fontsize=7)
    return save_figure(fig, path)


STUDY = Study(
    name="jerk",
    help="rms jerk with and without sensor noise, and the smoothing prior's effect",
    words="the AIC often exhibits jerky motion; this can be mitigated in the u-AIC by adding a smoothing "
    "prior",
    run=lambda seed, quick: jerk_study(seed, quick),
    claims=jerk_claims,
    draw=draw_jerk,
    caption="Joint 1's rms jerk in tracking: each controller with the default noise and without it (left), "
    "and the u-AIC with the smoothing prior against its variance sigma_p (right; lines: the plain u-AIC "
    "and the AIC). Look at which bar is taller with the default noise, and how much of it goes without "
    "velocity noise.",
    controllers=("aic", "uaic"),
)
