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

from typing import Any

import numpy as np

from .controllers import inverse_dynamics_feedforward, panda_controller
from .experiments import tracking_experiment, tracking_metrics
from .run import run

__all__ = ["SIGMA_U", "SIGMA_OL_SWEEP", "feedforward_study"]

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
    gains = {key: 2.0 * np.asarray(value) for key, value in plain.gains.items()}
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


def feedforward_verdicts(result: dict) -> list[dict]:
    """Each feed-forward entry against the plain u-AIC: (what, sigma_ol, RMSE, ratio, holds)."""
    base = result["uaic_tracking_rmse"]
    entries = [
        (f"f_ol(q_ref) at sigma_ol = {s:.3g}", r) for s, r in zip(result["sigma_ol"], result["tracking_rmse"])
    ]
    entries += [
        (
            f"full feedback (gains and f_ol doubled, sigma_ol = sigma_u = {result['sigma_u']:g})",
            result["full_feedback_tracking_rmse"],
        ),
        (
            f"f_ol(mu_x) from the belief at sigma_ol = {result['belief_feedforward_sigma_ol']:g}",
            result["belief_feedforward_tracking_rmse"],
        ),
    ]
    return [dict(what=w, tracking_rmse=r, ratio=r / base, holds=bool(r < base)) for w, r in entries]
