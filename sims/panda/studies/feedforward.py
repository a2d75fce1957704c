"""``fgai panda feedforward``: what the inverse-dynamics feed-forward prior does to tracking,
as a function of its weight.

The paper's feed-forward prior p(u) = N(f_ol(mu_x), sigma_ol) makes the action the
precision-weighted average mu_u = (f_ol sigma_u + f* sigma_ol) / (sigma_ol + sigma_u)
(eq. actions_openloop). At sigma_ol = sigma_u (the registry's ``uaic-ff``) that halves the
tuned PID term, so the study measures, on joint 1's tracking run (RMSE over t >= 4 s):

- a sweep of sigma_ol, log-spaced from 1e-3 to 10 x sigma_u (:data:`SIGMA_OL_SWEEP`), with
  f_ol computed from the reference;
- ``full_feedback``: Kp, Kd, Ki and f_ol all doubled at sigma_ol = sigma_u, so that
  mu_u = f* + f_ol: the tuned feedback kept whole, the feed-forward added on top;
- ``belief_feedforward``: f_ol(mu_x) from the belief, as the paper writes it, at
  sigma_ol = sigma_u;
- the plain u-AIC, the baseline every entry is compared with.

The reference's acceleration is derived from the reference itself (see
:class:`~factorgraph_ai.sims.panda.controllers.InverseDynamicsFeedforward`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from factorgraph_ai.files import save_figure

from ...claims import Claim, judge
from ..controllers import inverse_dynamics_feedforward, panda_controller
from ..experiments import tracking_experiment, tracking_metrics
from ..run import run
from .base import Study
from .figures import figure

__all__ = [
    "SIGMA_U",
    "SIGMA_OL_SWEEP",
    "feedforward_study",
    "feedforward_claims",
    "draw_feedforward",
    "STUDY",
]

#: The u-AIC's action variance on the Panda (the paper-panda preset).
SIGMA_U = 1.0
#: sigma_ol from 1e-3 to 10 x sigma_u, two values a decade (9 values).
SIGMA_OL_SWEEP = tuple(float(s) for s in np.logspace(-3, 1, 9) * SIGMA_U)
#: ``quick``: 1e-3, 0.1 and 10 x sigma_u, and a 5 s run.
QUICK_SWEEP = SIGMA_OL_SWEEP[::4]


def _tracking_rmse(controller: Any, T: float, seed: int) -> float:
    """Joint 1's tracking RMSE over t >= 4 s of the default tracking run."""
    traj = run(controller, tracking_experiment((1,), T=T), seed=seed)
    return float(tracking_metrics(traj)["rmse_after_4s"][0])


def _full_feedback_controller() -> Any:
    """Gains and f_ol doubled at sigma_ol = sigma_u: mu_u = (2 f* + 2 f_ol) / 2 = f* + f_ol."""
    plain = panda_controller("uaic")
    gains: dict[str, Any] = {key: 2.0 * np.asarray(value) for key, value in plain.gains.items()}
    return panda_controller(
        "uaic-ff", feedforward=(inverse_dynamics_feedforward(scale=2.0), SIGMA_U), **gains
    )


def feedforward_study(seed: int = 0, quick: bool = False) -> dict:
    """Tracking RMSE against sigma_ol, and the three single runs of the module docstring."""
    T = 5.0 if quick else 4.0 + 2.0 * np.pi
    sweep = QUICK_SWEEP if quick else SIGMA_OL_SWEEP
    rmse = [
        _tracking_rmse(panda_controller("uaic-ff", feedforward=(inverse_dynamics_feedforward(), s)), T, seed)
        for s in sweep
    ]
    belief = panda_controller("uaic-ff", feedforward=(inverse_dynamics_feedforward(source="belief"), SIGMA_U))
    return {
        "sigma_ol": list(sweep),
        "tracking_rmse": rmse,
        "uaic_tracking_rmse": _tracking_rmse(panda_controller("uaic"), T, seed),
        "full_feedback_tracking_rmse": _tracking_rmse(_full_feedback_controller(), T, seed),
        "belief_feedforward_tracking_rmse": _tracking_rmse(belief, T, seed),
        "sigma_u": SIGMA_U,
        "belief_feedforward_sigma_ol": SIGMA_U,
        "T": T,
        "seed": seed,
        "quick": quick,
    }


def feedforward_claims(r: dict) -> list[Claim]:
    """Holds when the feedback kept whole plus f_ol tracks better than the plain u-AIC."""
    base = r["uaic_tracking_rmse"]
    at_one = dict(zip(r["sigma_ol"], r["tracking_rmse"])).get(r["sigma_u"])
    best = min(zip(r["tracking_rmse"], r["sigma_ol"]))
    full, belief = r["full_feedback_tracking_rmse"], r["belief_feedforward_tracking_rmse"]
    weight = (
        ""
        if at_one is None
        else f"at sigma_ol = sigma_u = {r['sigma_u']:g} the RMSE ratio is {at_one / base:.3g}; "
    )
    measured = (
        f"with the feedback kept whole (gains and f_ol doubled, mu_u = f* + f_ol) {full:.3g} rad against the "
        f"plain u-AIC's {base:.3g} (ratio {full / base:.3g}); {weight}"
        f"f_ol(mu_x) from the belief gives ratio {belief / base:.3g}; the sweep's lowest is {best[0]:.3g} "
        "rad "
        f"at sigma_ol = {best[1]:.3g}, where f_ol alone nearly drives the arm (the simulated model is exact, "
        "so small sigma_ol is not comparable with a real robot's)"
    )
    return [
        judge(
            STUDY.words,
            full < base,
            measured,
            "full-feedback RMSE / plain u-AIC RMSE < 1",
            values=dict(ratio=full / base),
        )
    ]


def draw_feedforward(result: dict, path: str | os.PathLike) -> Path:
    """Tracking RMSE against sigma_ol, the plain u-AIC and the two single runs as lines."""
    fig, (ax,) = figure()
    ax.loglog(result["sigma_ol"], result["tracking_rmse"], "o-", label="u-AIC + f_ol(q_ref)")
    lines = (
        ("uaic_tracking_rmse", "plain u-AIC", "k"),
        ("full_feedback_tracking_rmse", "full feedback + f_ol (sigma_ol = sigma_u)", "C2"),
        ("belief_feedforward_tracking_rmse", "f_ol(mu_x) (sigma_ol = sigma_u)", "C3"),
    )
    for key, label, color in lines:
        ax.axhline(result[key], color=color, ls="--" if color != "k" else "-", lw=1.2, label=label)
    ax.axvline(result["sigma_u"], color="0.6", ls=":", lw=1)
    ax.set_xlabel("sigma_ol (sigma_u = 1)")
    ax.set_ylabel("joint-1 tracking RMSE, t >= 4 s [rad]")
    ax.legend(fontsize=7)
    return save_figure(fig, path)


STUDY = Study(
    name="feedforward",
    help="tracking RMSE against the feed-forward prior's weight sigma_ol",
    words="designing a feed-forward signal to supplement the feedback "
    "controller consistently improves performance",
    run=lambda seed, quick: feedforward_study(seed, quick),
    claims=feedforward_claims,
    draw=draw_feedforward,
    caption="Joint 1's tracking RMSE against the feed-forward prior's variance sigma_ol (log-log; dotted: "
    "sigma_ol = sigma_u), beside the plain u-AIC (black) and the two single runs (dashed). Look for where "
    "the sweep crosses the black line: below it the feed-forward helps; the green dashed line is the "
    "feedback kept whole.",
    controllers=("uaic", "uaic-ff"),
)
