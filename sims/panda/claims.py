"""The Panda studies of the paper's claims, one table: how each runs, which of the paper's
sentences it measures, and the verdict it reaches. ``fgai panda <study>`` and the report
(:func:`factorgraph_ai.sims.panda.report.panda_sections`) both read :data:`STUDIES`.

A verdict is "holds", "FAILS" or "not comparable", with the numbers it rests on; a
criterion is fixed here, beside the claim, and nothing is tuned to meet it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .controllers import panda_controller
from .disturbance import disturbance
from .feedforward import feedforward_study
from .studies import (
    NO_SENSOR_VARIANCE,
    aic_tuning_study,
    initial_conditions_study,
    integral_study,
    jerk_study,
    observability_study,
)

__all__ = ["CLAIM_RATIO", "Study", "STUDIES", "verdict_word"]

#: The AIC/u-AIC ratio at which "much more" / "does not converge, tracks it" count as holding.
CLAIM_RATIO = 5.0
#: The observability study: the u-AIC's control "irrespective of the number of sensors" holds
#: when removing the velocity sensor changes its tracking RMSE by less than this factor.
SENSOR_INDEPENDENCE = 2.0


def verdict_word(holds: bool | None) -> str:
    return "not comparable" if holds is None else ("holds" if holds else "FAILS")


@dataclass(frozen=True)
class Study:
    """One claim's study: its command's help, the paper's words, how it runs and its verdict."""

    help: str
    words: str
    run: Callable[[int, bool], dict]
    verdict: Callable[[dict], str]


def _disturbance(seed: int, quick: bool) -> dict:
    makers = {"AIC": lambda: panda_controller("aic"), "u-AIC": lambda: panda_controller("uaic")}
    return disturbance(makers, seed=seed, quick=quick)


def _feedforward_verdict(r: dict) -> str:
    base = r["uaic_tracking_rmse"]
    at_one = dict(zip(r["sigma_ol"], r["tracking_rmse"])).get(r["sigma_u"])
    best = min(zip(r["tracking_rmse"], r["sigma_ol"]))
    full, belief = r["full_feedback_tracking_rmse"], r["belief_feedforward_tracking_rmse"]
    weight = (
        ""
        if at_one is None
        else f"at sigma_ol = sigma_u = {r['sigma_u']:g} the RMSE ratio is "
        f"{at_one / base:.3g} ({verdict_word(at_one < base)}); "
    )
    return (
        f"**{verdict_word(full < base)}** with the feedback kept whole: {weight}gains and f_ol doubled "
        f"(mu_u = f* + f_ol) give {full:.3g} rad against the plain "
        f"u-AIC's {base:.3g} (ratio {full / base:.3g}); "
        f"f_ol(mu_x) from the belief gives ratio {belief / base:.3g}; "
        f"the sweep's lowest is {best[0]:.3g} rad at "
        f"sigma_ol = {best[1]:.3g}, where f_ol alone nearly drives the arm (the simulated model is exact, "
        "so small sigma_ol is not comparable with a real robot's)."
    )


def _disturbance_verdict(r: dict) -> str:
    a, u = r["rows"]["AIC"], r["rows"]["u-AIC"]
    ratio = a["overshoot_rad"] / u["overshoot_rad"]
    return (
        f"**{verdict_word(ratio >= CLAIM_RATIO)}**: overshoot after the release, AIC / u-AIC = {ratio:.3g} "
        f"(criterion >= {CLAIM_RATIO:g}, as the interaction run); overshoot {a['overshoot_rad']:.3g} / "
        f"{u['overshoot_rad']:.3g} rad, tracking RMSE "
        f"{a['tracking_rmse']:.3g} / {u['tracking_rmse']:.3g} rad, "
        f"peak torque {a['peak_torque']:.3g} / {u['peak_torque']:.3g} N m."
    )


def _aic_tuning_verdict(r: dict) -> str:
    paper = r["rows"]["paper"]
    parts = [
        f"{name}: overshoot x{row['overshoot_rad'] / paper['overshoot_rad']:.3g}, "
        f"RMSE x{row['tracking_rmse'] / paper['tracking_rmse']:.3g}"
        for name, row in r["rows"].items()
        if name != "paper"
    ]
    return (
        f"**{verdict_word(r['holds'])}** (every tuning that lowers the tracking RMSE raises the overshoot): "
        f"against the paper's tuning (overshoot {paper['overshoot_rad']:.3g} rad, RMSE "
        f"{paper['tracking_rmse']:.3g} rad), " + "; ".join(parts) + "."
    )


def _integral_verdict(r: dict) -> str:
    parts = [f"Ki {k:g}: t_s {t:.3g} s, e_ss {e:.3g} rad" for k, t, e in zip(r["Ki"], r["t_s"], r["e_ss"])]
    settled = sum(r["settled"])
    return (
        f"**{verdict_word(r['holds'])}** (a larger Ki settles sooner and nearer than the paper's 0.01): "
        + "; ".join(parts)
        + f". {settled} of {len(r['Ki'])} settle within the 0.5 % band before the run ends "
        "(t_s = the rest of the run otherwise); the integral clamp of "
        "+-200 lets a large Ki wind up during the hold."
    )


def _initial_verdict(r: dict) -> str:
    a, u = r["spread"]["AIC"], r["spread"]["u-AIC"]
    return (
        f"**{verdict_word(r['min_ratio'] >= CLAIM_RATIO)}** (the AIC never converges, from any start): over "
        f"{r['starts']} starts the AIC's RMSE is {a['mean']:.4g} +- {a['std']:.2g} rad ({a['min']:.4g} to "
        f"{a['max']:.4g}), the u-AIC's {u['mean']:.3g} +- "
        f"{u['std']:.2g} rad ({u['min']:.3g} to {u['max']:.3g}); "
        f"the smallest AIC / u-AIC ratio is {r['min_ratio']:.3g} (criterion >= {CLAIM_RATIO:g})."
    )


def _observability_verdict(r: dict) -> str:
    rows = r["rows"]
    aic = rows["AIC, no velocity sensor"]["tracking_rmse"] / rows["AIC, both sensors"]["tracking_rmse"]
    uaic = rows["u-AIC, no velocity sensor"]["tracking_rmse"] / rows["u-AIC, both sensors"]["tracking_rmse"]
    return (
        f"AIC **{verdict_word(aic >= CLAIM_RATIO)}** (it loses control: tracking RMSE x{aic:.3g} without the "
        f"velocity sensor, criterion >= {CLAIM_RATIO:g}); u-AIC "
        f"**{verdict_word(uaic < SENSOR_INDEPENDENCE)}** "
        f"(its RMSE changes x{uaic:.3g}, criterion < {SENSOR_INDEPENDENCE:g}): f* has the same form, but the "
        "velocity belief it reads is no longer observed; the paper's "
        "p(x) is diagonal in [q, q'] and x_hat is a "
        "given input, so the position sensor never informs mu' and the D term stops damping. "
        f"(Sensor removed: variance {NO_SENSOR_VARIANCE:g}.)"
    )


def _jerk_verdict(r: dict) -> str:
    rows = r["rows"]
    a, u = rows["AIC, default noise"]["rms_jerk"], rows["u-AIC, default noise"]["rms_jerk"]
    a0, u0 = rows["AIC, no velocity noise"]["rms_jerk"], rows["u-AIC, no velocity noise"]["rms_jerk"]
    smooth = ", ".join(
        f"sigma_p {s:g}: {row['rms_jerk']:.3g} N m/s (RMSE {row['tracking_rmse']:.3g} rad)"
        for s, row in zip(r["smoothing_sigma_p"], r["smoothing"])
    )
    return (
        f"**{verdict_word(a > u)}** on this simulation (premise: the "
        f"AIC is the jerky one): rms jerk AIC {a:.3g}, "
        f"u-AIC {u:.3g} N m/s. Cause: velocity-sensor noise; without "
        f"it AIC {a0:.3g}, u-AIC {u0:.3g} N m/s. The "
        "u-AIC's mu_u = f* passes Kd times its noisy velocity belief "
        "to the torque each tick, while the AIC's "
        "action integrates (u += -h kappa_a dF/dy) and so filters it; the rest is the u-AIC tracking the "
        f"reference at all. Smoothing prior: {smooth} (a small sigma_p lags the loop until it oscillates)."
    )


STUDIES: dict[str, Study] = {
    "feedforward": Study(
        "tracking RMSE against the feed-forward prior's weight sigma_ol",
        "designing a feed-forward signal to supplement the feedback "
        "controller consistently improves performance",
        lambda seed, quick: feedforward_study(seed, quick),
        _feedforward_verdict,
    ),
    "disturbance": Study(
        "joints 1-4 follow a sum of sinusoids while the scripted person pushes, pulls and holds",
        "the same behavior is observed when the robot is disturbed while performing a complicated trajectory",
        _disturbance,
        _disturbance_verdict,
    ),
    "aic-tuning": Study(
        "the AIC's kappa_mu, kappa_a and precisions raised, on interaction and tracking",
        "a more aggressive tuning of the AIC would result in high overshoots",
        lambda seed, quick: aic_tuning_study(seed, quick),
        _aic_tuning_verdict,
    ),
    "integral": Study(
        "the u-AIC's Ki swept: settling time and final error after the interaction's release",
        "faster convergence to zero steady-state error for the u-AIC can "
        "be achieved through tuning of the integral action",
        lambda seed, quick: integral_study(seed, quick),
        _integral_verdict,
    ),
    "initial-conditions": Study(
        "tracking from 10 starts off the reference: the spread of the RMSE",
        "the AIC never converges to the reference trajectory, and "
        "this is independent of the initial conditions",
        lambda seed, quick: initial_conditions_study(seed, quick),
        _initial_verdict,
    ),
    "observability": Study(
        "AIC and u-AIC without the velocity sensor",
        "if a system is not observable, it is not controllable (AIC); the u-AIC has a control law "
        "irrespective of the number of sensors",
        lambda seed, quick: observability_study(seed, quick),
        _observability_verdict,
    ),
    "jerk": Study(
        "rms jerk with and without sensor noise, and the smoothing prior's effect",
        "the AIC often exhibits jerky motion; this can be mitigated in the u-AIC by adding a smoothing prior",
        lambda seed, quick: jerk_study(seed, quick),
        _jerk_verdict,
    ),
}
