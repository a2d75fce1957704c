"""The claims of the Panda experiments (tracking, interaction and the controller comparison),
each judged from the experiment's metrics as a :class:`~factorgraph_ai.sims.claims.Claim`.
The studies' claims live with their studies (:mod:`factorgraph_ai.sims.panda.studies`).

- :func:`tracking_claim`: "AIC does not converge to the reference, u-AIC tracks it": the
  ratio AIC / u-AIC of joint 1's tracking RMSE over t >= 4 s, at least :data:`CLAIM_RATIO`;
- :func:`interaction_claim`: "AIC overshoots much more than the u-AIC after the interaction":
  the ratio AIC / u-AIC of joint 3's overshoot after the release, at least :data:`CLAIM_RATIO`;
- :func:`extension_claims`: each u-AIC extension (feed-forward, smoothing, control cost)
  lowers its metric against the plain u-AIC (ratio below 1); not comparable when the
  comparison did not run that controller (``fgai reproduce --quick``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..claims import Claim, judge, not_comparable
from .compare import COMPARE_COLUMNS

__all__ = ["CLAIM_RATIO", "EXTENSIONS", "tracking_claim", "interaction_claim", "extension_claims"]

#: The AIC/u-AIC ratio at which "much more" / "does not converge, tracks it" count as holding.
CLAIM_RATIO = 5.0


def _aic_over_uaic_claim(metrics: Mapping[str, Any], key: str, joint: int, claim: str, measure: str) -> Claim:
    """The ratio AIC / u-AIC of ``metrics[...][key]`` on ``joint`` (1-based), against CLAIM_RATIO."""
    a, u = (float(np.asarray(metrics[k][key])[joint - 1]) for k in ("AIC", "u-AIC"))
    ratio = a / u if u > 0 else math.inf
    return judge(
        claim,
        bool(ratio >= CLAIM_RATIO),
        f"{measure}, AIC / u-AIC = {ratio:.3g}",
        f">= {CLAIM_RATIO:g}",
        values=dict(measure=f"{measure}, AIC / u-AIC", aic=a, uaic=u, ratio=ratio),
    )


def tracking_claim(metrics: Mapping[str, Any], joint: int = 1) -> Claim:
    """AIC / u-AIC RMSE of ``joint`` over t >= 4 s; ``metrics`` maps "AIC" and "u-AIC" to tracking metrics."""
    return _aic_over_uaic_claim(
        metrics,
        "rmse_after_4s",
        joint,
        "AIC does not converge to the reference, u-AIC tracks it",
        f"tracking RMSE of joint {joint} over t >= 4 s",
    )


def interaction_claim(metrics: Mapping[str, Any], joint: int = 3) -> Claim:
    """AIC / u-AIC overshoot of ``joint`` after the release; ``metrics`` maps "AIC" and "u-AIC"
    to interaction metrics."""
    return _aic_over_uaic_claim(
        metrics,
        "overshoot_rad",
        joint,
        "AIC overshoots much more than the u-AIC after the interaction",
        f"overshoot of joint {joint} after the release",
    )


#: (controller, the metric it should lower, the claim, the cause if it does not) of each extension.
EXTENSIONS = (
    (
        "uaic-ff",
        "tracking_rmse",
        "the inverse-dynamics feed-forward, at sigma_ol = sigma_u = 1 (the registry's uaic-ff), lowers the "
        "tracking RMSE vs the plain u-AIC",
        "at sigma_ol = sigma_u the action is the precision-weighted average of f* and f_ol, which halves "
        "the tuned PID term; the feed-forward study below sweeps the weight",
    ),
    ("uaic-smooth", "rms_jerk", "smoothing lowers rms_jerk vs the plain u-AIC", ""),
    ("uaic-cc", "effort", "the control cost lowers the effort vs the plain u-AIC", ""),
)


def extension_claims(rows: Mapping[str, Any]) -> list[Claim]:
    """The three extension claims from compare()'s rows; not comparable for a controller not run."""
    found = []
    for name, key, text, cause in EXTENSIONS:
        if name in rows and "uaic" in rows:
            found.append(_measured_extension(rows, name, key, text, cause))
        else:
            found.append(
                not_comparable(
                    text,
                    f"{name} was not run (quick mode: the comparison runs fewer controllers)",
                    criterion="< 1",
                    values=dict(controller=name, metric=key),
                )
            )
    return found


def _measured_extension(rows: Mapping[str, Any], name: str, key: str, text: str, cause: str) -> Claim:
    """``name``'s ``key`` against the plain u-AIC's, and the ratios of its other columns."""
    base, value = float(rows["uaic"][key]), float(rows[name][key])
    ratio = value / base if base > 0 else math.inf
    side = {
        k: float(rows[name][k]) / float(rows["uaic"][k])
        for k in COMPARE_COLUMNS
        if k != key and float(rows["uaic"][k]) > 0
    }
    others = ", ".join(f"{k} x{v:.3g}" for k, v in side.items())
    return judge(
        text,
        bool(ratio < 1.0),
        f"{key} {name} / uaic = {ratio:.3g}; the other columns change by {others}",
        "< 1",
        cause=cause if ratio >= 1.0 else "",
        values=dict(controller=name, metric=key, uaic=base, value=value, ratio=ratio, other_ratios=side),
    )
