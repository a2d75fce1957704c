"""The paper's Panda claims that had no experiment: each a study that runs the registry's
controllers with the paper's tunings, measures, and never tunes to make a claim hold.

- :func:`aic_tuning_study`: "a more aggressive tuning of the AIC would result in high
  overshoots": each of kappa_mu, kappa_a, the sensory precisions and the goal-prior
  precisions raised 2x and 4x (quick: 4x of kappa_a only), on the interaction run
  (overshoot of joint 3) and on tracking (joint 1's RMSE, the reason to tune harder).
- :func:`integral_study`: "faster convergence to zero steady-state error for the u-AIC can
  be achieved through tuning of the integral action": Ki swept on the interaction run;
  after the release, joint 3's settling time (0.5 % band of its distance to the set point at
  the release) and its final error.
- :func:`initial_conditions_study`: "the AIC never converges to the reference trajectory,
  and this is independent of the initial conditions": 10 starts off the reference (joints
  1-4 offset uniformly in +-0.2 rad, seeded), joint 1's RMSE over t >= 4 s of each controller.

``quick=True`` (tests, ``fgai reproduce --quick``): tracking 5 s, the compressed interaction
script of the report's quick mode, and fewer values in each sweep.
- :func:`observability_study`: "if a system is not observable, it is not controllable" (the
  AIC) while the u-AIC's control law holds "irrespective of the number of sensors": the
  velocity sensor removed (its variance set to 1e8, a precision of 1e-8, in both models)
  on tracking and interaction.
- :func:`jerk_study`: "the AIC often exhibits jerky motion", against the measured opposite:
  joint 1's rms jerk in tracking with and without sensor noise, and the u-AIC's smoothing
  prior at several variances.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from factorgraph_ai.models import load_preset

from ..metrics import SETTLING_THRESHOLD, step_response_info
from .controllers import panda_controller
from .experiments import interaction_experiment, interaction_metrics, tracking_experiment, tracking_metrics
from .run import Experiment, run

__all__ = [
    "aic_tuning_study",
    "integral_study",
    "initial_conditions_study",
    "observability_study",
    "jerk_study",
    "KI_SWEEP",
    "SMOOTHING_SWEEP",
    "NO_SENSOR_VARIANCE",
]

#: Ki of the u-AIC swept by :func:`integral_study` (the paper's 0.01 first).
KI_SWEEP = (0.01, 0.03, 0.1, 0.3, 1.0)
#: The smoothing prior's variances sigma_p swept by :func:`jerk_study` (smaller: smoother).
SMOOTHING_SWEEP = (10.0, 1.0, 0.1, 0.01)
#: A removed sensor: its variance, so its precision is 1e-8 and its readings count for nothing.
NO_SENSOR_VARIANCE = 1e8
#: Quick runs: tracking and interaction shortened as in ``fgai reproduce --quick``.
QUICK_TRACKING = dict(T=5.0)
QUICK_INTERACTION = dict(T=8.0, push=(0.5, 1.5), pull=(2.0, 3.0), hold=(3.5, 5.5))


def _tracking(quick: bool, **changes: Any) -> Experiment:
    exp = tracking_experiment((1,), **(QUICK_TRACKING if quick else {}))
    return dataclasses.replace(exp, **changes) if changes else exp


def _interaction(quick: bool) -> Experiment:
    return interaction_experiment(**(QUICK_INTERACTION if quick else {}))


def _tracking_rmse(controller: Any, exp: Experiment, seed: int) -> float:
    return float(tracking_metrics(run(controller, exp, seed=seed))["rmse_after_4s"][0])


def _overshoot(controller: Any, exp: Experiment, seed: int, joint: int = 3) -> float:
    return float(interaction_metrics(run(controller, exp, seed=seed), exp)["overshoot_rad"][joint - 1])


# --------------------------------------------------------------------------- aggressive AIC tuning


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
    tunings = {"paper": {}}
    tunings.update({f"{name} x{f:g}": change(f) for name, change in knobs.items() for f in factors})
    return tunings


def aic_tuning_study(seed: int = 0, quick: bool = False) -> dict:
    """Overshoot (joint 3, interaction) and tracking RMSE (joint 1) of each AIC tuning."""
    track, inter = _tracking(quick), _interaction(quick)
    rows = {}
    for name, change in _aic_tunings(quick).items():
        rows[name] = dict(
            overshoot_rad=_overshoot(panda_controller("aic", **change), inter, seed),
            tracking_rmse=_tracking_rmse(panda_controller("aic", **change), track, seed),
        )
    paper = rows["paper"]
    harder = [r for n, r in rows.items() if n != "paper" and r["tracking_rmse"] < paper["tracking_rmse"]]
    holds = bool(harder) and all(r["overshoot_rad"] > paper["overshoot_rad"] for r in harder)
    return dict(rows=rows, seed=seed, quick=quick, holds=holds)


# --------------------------------------------------------------------------- integral gain


def _settling_after_release(traj: dict, exp: Experiment, joint: int = 3) -> tuple[float, float]:
    """Joint's settling time after the release (0.5 % band of the distance to the set point at
    the release; T - release if it never settles) and its final error."""
    t, q = traj["t"], traj["q"][:, joint - 1]
    release = exp.info["hold"][1]
    after = t >= release
    q_set = float(exp.q0[joint - 1])
    y = q[after] - q[after][0]
    _, settle = step_response_info(t[after] - release, y[None], np.array([q_set - q[after][0]]))
    t_s = float(settle[0]) if np.isfinite(settle[0]) else float(t[-1] + traj["dt"] - release)
    return t_s, float(abs(q[-1] - q_set))


def integral_study(seed: int = 0, quick: bool = False) -> dict:
    """The u-AIC's t_s and e_ss of joint 3 after the interaction's release, for each Ki."""
    exp = _interaction(quick)
    sweep = KI_SWEEP[::2] if quick else KI_SWEEP
    t_s, e_ss, settled = [], [], []
    for ki in sweep:
        traj = run(panda_controller("uaic", Ki=ki), exp, seed=seed)
        ts, err = _settling_after_release(traj, exp)
        t_s.append(ts)
        e_ss.append(err)
        settled.append(bool(ts < exp.T - exp.info["hold"][1]))
    # faster convergence to zero e_ss: some larger Ki settles sooner than the paper's and ends nearer
    holds = any(settled[k] and t_s[k] < t_s[0] and e_ss[k] < e_ss[0] for k in range(1, len(sweep)))
    return dict(
        Ki=list(sweep),
        t_s=t_s,
        e_ss=e_ss,
        settled=settled,
        band=SETTLING_THRESHOLD,
        seed=seed,
        quick=quick,
        holds=holds,
    )


# --------------------------------------------------------------------------- initial conditions


def _starts(count: int, seed: int) -> np.ndarray:
    """``count`` start offsets [count, 7]: joints 1-4 uniform in +-0.2 rad, the rest 0."""
    offsets = np.zeros((count, 7))
    offsets[:, :4] = np.random.default_rng(seed).uniform(-0.2, 0.2, (count, 4))
    return offsets


def initial_conditions_study(seed: int = 0, quick: bool = False, count: int = 10) -> dict:
    """Joint 1's tracking RMSE (t >= 4 s) of AIC and u-AIC from ``count`` starts (quick: 3)."""
    count = 2 if quick else count
    base = _tracking(quick)
    rmse: dict[str, list[float]] = {"AIC": [], "u-AIC": []}
    for offset in _starts(count, seed):
        exp = dataclasses.replace(base, q0=np.asarray(base.q0) + offset)
        for title, name in (("AIC", "aic"), ("u-AIC", "uaic")):
            rmse[title].append(_tracking_rmse(panda_controller(name), exp, seed))
    spread = {
        t: dict(min=min(v), max=max(v), mean=float(np.mean(v)), std=float(np.std(v))) for t, v in rmse.items()
    }
    ratios = [a / u for a, u in zip(rmse["AIC"], rmse["u-AIC"])]
    return dict(rmse=rmse, spread=spread, min_ratio=min(ratios), seed=seed, quick=quick, starts=count)


# --------------------------------------------------------------------------- observability


def observability_study(seed: int = 0, quick: bool = False) -> dict:
    """Tracking RMSE (joint 1) and interaction overshoot (joint 3) with and without the
    velocity sensor, for AIC and u-AIC."""
    track, inter = _tracking(quick), _interaction(quick)
    rows = {}
    for title, name in (("AIC", "aic"), ("u-AIC", "uaic")):
        for sensors, change in (
            ("both sensors", {}),
            ("no velocity sensor", dict(sigma_y1=NO_SENSOR_VARIANCE)),
        ):
            rows[f"{title}, {sensors}"] = dict(
                tracking_rmse=_tracking_rmse(panda_controller(name, **change), track, seed),
                overshoot_rad=_overshoot(panda_controller(name, **change), inter, seed),
            )
    return dict(rows=rows, no_sensor_variance=NO_SENSOR_VARIANCE, seed=seed, quick=quick)


# --------------------------------------------------------------------------- jerk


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
        exp = _tracking(quick, **change)
        for title, name in (("AIC", "aic"), ("u-AIC", "uaic")):
            rows[f"{title}, {label}"] = _jerk_and_rmse(panda_controller(name), exp, seed)
    sweep = SMOOTHING_SWEEP[1:2] if quick else SMOOTHING_SWEEP
    smoothing = [_jerk_and_rmse(panda_controller("uaic", smoothing=s), _tracking(quick), seed) for s in sweep]
    return dict(rows=rows, smoothing_sigma_p=list(sweep), smoothing=smoothing, seed=seed, quick=quick)
