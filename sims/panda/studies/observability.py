"""``fgai panda observability``: "if a system is not observable, it is not controllable" (the
AIC) while the u-AIC's control law holds "irrespective of the number of sensors": the velocity
sensor removed (its variance set to :data:`NO_SENSOR_VARIANCE`, a precision of 1e-8, in both
models) on tracking and interaction."""

from __future__ import annotations

from typing import Any

from ...claims import Claim, judge
from ..claims import CLAIM_RATIO
from ..controllers import panda_controller
from .base import Study, interaction, overshoot, tracking, tracking_rmse
from .figures import two_metric_bars

__all__ = [
    "NO_SENSOR_VARIANCE",
    "SENSOR_INDEPENDENCE",
    "observability_study",
    "observability_claims",
    "STUDY",
]

#: A removed sensor: its variance, so its precision is 1e-8 and its readings count for nothing.
NO_SENSOR_VARIANCE = 1e8
#: The u-AIC's control "irrespective of the number of sensors" holds when removing the velocity
#: sensor changes its tracking RMSE by less than this factor.
SENSOR_INDEPENDENCE = 2.0


def observability_study(seed: int = 0, quick: bool = False) -> dict:
    """Tracking RMSE (joint 1) and interaction overshoot (joint 3) with and without the
    velocity sensor, for AIC and u-AIC."""
    track, inter = tracking(quick), interaction(quick)
    rows = {}
    for title, name in (("AIC", "aic"), ("u-AIC", "uaic")):
        sensors_removed: tuple[tuple[str, dict[str, Any]], ...] = (
            ("both sensors", {}),
            ("no velocity sensor", dict(sigma_y1=NO_SENSOR_VARIANCE)),
        )
        for sensors, change in sensors_removed:
            rows[f"{title}, {sensors}"] = dict(
                tracking_rmse=tracking_rmse(panda_controller(name, **change), track, seed),
                overshoot_rad=overshoot(panda_controller(name, **change), inter, seed),
            )
    return dict(rows=rows, no_sensor_variance=NO_SENSOR_VARIANCE, seed=seed, quick=quick)


def observability_claims(r: dict) -> list[Claim]:
    """Two claims: the AIC loses control without the velocity sensor, the u-AIC does not."""
    rows = r["rows"]
    aic = rows["AIC, no velocity sensor"]["tracking_rmse"] / rows["AIC, both sensors"]["tracking_rmse"]
    uaic = rows["u-AIC, no velocity sensor"]["tracking_rmse"] / rows["u-AIC, both sensors"]["tracking_rmse"]
    removed = f" (sensor removed: variance {r['no_sensor_variance']:g})"
    return [
        judge(
            "AIC: if a system is not observable, it is not controllable",
            aic >= CLAIM_RATIO,
            f"tracking RMSE x{aic:.3g} without the velocity sensor{removed}",
            f">= {CLAIM_RATIO:g}",
            values=dict(ratio=aic),
        ),
        judge(
            "u-AIC: a control law irrespective of the number of sensors",
            uaic < SENSOR_INDEPENDENCE,
            f"tracking RMSE x{uaic:.3g} without the velocity sensor{removed}",
            f"< {SENSOR_INDEPENDENCE:g}",
            cause=""
            if uaic < SENSOR_INDEPENDENCE
            else "f* has the same form, but the velocity belief it reads is no longer observed: the paper's "
            "p(x) is diagonal in [q, q'] and x_hat is a given input, so the position sensor never informs "
            "mu' "
            "and the D term stops damping",
            values=dict(ratio=uaic),
        ),
    ]


FIGURE_TITLE = "Panda without the velocity sensor: AIC against u-AIC"
STUDY = Study(
    name="observability",
    help="AIC and u-AIC without the velocity sensor",
    words="if a system is not observable, it is not controllable (AIC); the u-AIC has a control law "
    "irrespective of the number of sensors",
    run=lambda seed, quick: observability_study(seed, quick),
    claims=observability_claims,
    draw=lambda r, p: two_metric_bars(r, p, "tracking_rmse", "overshoot_rad", FIGURE_TITLE),
    caption="AIC and u-AIC with both sensors and without the velocity sensor: joint 1's tracking RMSE "
    "(left) and joint 3's overshoot after the interaction's release (right); bars from "
    "zero. Look at how far "
    "each controller's bar rises when its velocity sensor is removed.",
    controllers=("aic", "uaic"),
)
