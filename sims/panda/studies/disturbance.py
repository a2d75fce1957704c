"""``fgai panda disturbance``: the scripted person of the interaction run, while the arm
follows a trajectory.

The paper: "The same behavior is observed when the robot is disturbed while performing a
complicated trajectory." Here joints 1 to 4 follow a sum of two sinusoids each
(:func:`disturbance_experiment`), and the person pushes link 5, pulls it, then grabs the
arm and holds it where it is, and lets go (:class:`TrajectoryDisturbance`). Each
controller also runs the same trajectory undisturbed, and the metrics compare the two:

- ``tracking_rmse`` (rad): RMS of q - q_ref over the disturbed run, mean over joints 1-4;
- ``overshoot_rad`` (rad): after the release, the largest excursion of q away from the same
  controller's undisturbed run, past it on the side opposite to the deviation at the release
  (as the interaction's overshoot), the largest of joints 1-4;
- ``peak_torque`` (N m): the largest |commanded torque| from the push to the release.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...claims import Claim, judge
from ..claims import CLAIM_RATIO
from ..controllers import panda_controller
from ..experiments import NOISE_DQ, NOISE_Q, InteractionScript
from ..model import TRACKING_BASE_POSE
from ..run import Experiment, run
from ..sim import PandaSim
from .base import Study
from .figures import two_metric_bars

__all__ = [
    "TrajectoryDisturbance",
    "disturbance_experiment",
    "disturbance_metrics",
    "disturbance",
    "disturbance_claims",
    "STUDY",
]

#: The moving joints (1-based) and, per sinusoid, amplitude [rad] and angular frequency [rad/s].
MOVING = (1, 2, 3, 4)
SINUSOIDS = ((0.15, 0.8), (0.08, 2.1))


class TrajectoryDisturbance(InteractionScript):
    """The interaction's push and pull, then a hold where the arm is when the hold starts."""

    def __call__(self, sim: PandaSim, t: float) -> None:
        if self.hold[0] <= t and self._hold_start is None:
            self.q_set = sim.data.qpos[sim.panda.qpos_adr].copy()  # hold it where it is
        super().__call__(sim, t)


def _reference(base: np.ndarray, mask: np.ndarray) -> Any:
    """q_ref = base + sum_i A_i sin(w_i t + phi_ij) on the moving joints, and its velocity."""
    phase = np.arange(7)[None, :]  # a different phase on each joint

    def reference(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, float)[:, None]
        q, dq = np.zeros((len(t), 7)), np.zeros((len(t), 7))
        for i, (a, w) in enumerate(SINUSOIDS):
            q += a * np.sin(w * t + (i + 1) * phase)
            dq += a * w * np.cos(w * t + (i + 1) * phase)
        return base + q * mask, dq * mask

    return reference


def disturbance_experiment(
    T: float = 14.0,
    push: tuple[float, float] = (2.0, 3.5),
    pull: tuple[float, float] = (4.5, 6.0),
    hold: tuple[float, float] = (7.0, 9.0),
    force_newton: float = 20.0,
    disturbed: bool = True,
    base_pose: Sequence[float] | np.ndarray = TRACKING_BASE_POSE,
) -> Experiment:
    """Joints 1-4 follow the sum of sinusoids; with ``disturbed`` the person acts (link 5)."""
    base = np.asarray(base_pose, float)
    mask = np.zeros(7)
    mask[[j - 1 for j in MOVING]] = 1.0
    reference = _reference(base, mask)
    q0, dq0 = (a[0] for a in reference(np.zeros(1)))
    force = force_newton * np.array([-np.sin(base[0]), np.cos(base[0]), 0.0])
    script = TrajectoryDisturbance(base, 5, force, push, pull, hold, np.zeros(7), hold_ramp=0.0)
    exp = Experiment(
        q0=q0, dq0=dq0, reference=reference, T=T, name="disturbance", noise_q=NOISE_Q, noise_dq=NOISE_DQ
    )
    info = dict(push=tuple(push), pull=tuple(pull), hold=tuple(hold), moving=MOVING, sinusoids=SINUSOIDS)
    if not disturbed:
        return dataclasses.replace(exp, info=info)
    return dataclasses.replace(exp, disturbance=script, setup=lambda sim: script.reset(), info=info)


def disturbance_metrics(traj: dict, undisturbed: dict, exp: Experiment) -> dict:
    """The module docstring's three metrics of a disturbed run beside its undisturbed twin."""
    t, q, u = traj["t"], traj["q"], traj["u"]
    moving = [j - 1 for j in exp.info["moving"]]
    (push0, _), (_, release) = exp.info["push"], exp.info["hold"]
    dev = (q - undisturbed["q"])[:, moving]
    after = t >= release
    side = np.sign(dev[int(np.argmax(after))])
    past = (-side * dev[after]).max(axis=0)
    window = (t >= push0) & (t < release)
    return {
        "tracking_rmse": float(np.mean(np.sqrt(np.mean((q - traj["reference"])[:, moving] ** 2, axis=0)))),
        "overshoot_rad": float(np.max(np.maximum(past, 0.0))),
        "peak_torque": float(np.abs(u[window]).max()),
    }


def disturbance(makers: dict, seed: int = 0, quick: bool = False) -> dict:
    """Every controller of ``makers`` ({title: factory}) disturbed and undisturbed: {"rows": {...}}."""
    timing: dict = dict(T=8.0, push=(1.0, 2.0), pull=(2.5, 3.5), hold=(4.0, 5.0)) if quick else {}
    exp = disturbance_experiment(**timing)
    calm = disturbance_experiment(disturbed=False, **timing)
    rows = {}
    for title, make in makers.items():
        traj, twin = run(make(), exp, seed=seed), run(make(), calm, seed=seed)
        rows[title] = disturbance_metrics(traj, twin, exp)
    return {"rows": rows, "T": exp.T, "seed": seed, "quick": quick, **exp.info}


def _run(seed: int, quick: bool) -> dict:
    makers = {"AIC": lambda: panda_controller("aic"), "u-AIC": lambda: panda_controller("uaic")}
    return disturbance(makers, seed=seed, quick=quick)


def disturbance_claims(r: dict) -> list[Claim]:
    """The interaction claim's criterion, on the disturbed trajectory: AIC / u-AIC overshoot."""
    a, u = r["rows"]["AIC"], r["rows"]["u-AIC"]
    ratio = a["overshoot_rad"] / u["overshoot_rad"]
    measured = (
        f"overshoot after the release, AIC / u-AIC = {ratio:.3g}; overshoot {a['overshoot_rad']:.3g} / "
        f"{u['overshoot_rad']:.3g} rad, tracking RMSE {a['tracking_rmse']:.3g} / {u['tracking_rmse']:.3g} "
        "rad, "
        f"peak torque {a['peak_torque']:.3g} / {u['peak_torque']:.3g} N m"
    )
    cause = (
        "the arm held against a moving reference leaves the u-AIC's PD term a large error to close at the "
        "release, so the u-AIC overshoots too"
        if ratio < CLAIM_RATIO
        else ""
    )
    return [
        judge(
            STUDY.words,
            ratio >= CLAIM_RATIO,
            measured,
            f">= {CLAIM_RATIO:g}, as the interaction run",
            cause=cause,
            values=dict(ratio=ratio),
        )
    ]


FIGURE_TITLE = "Panda disturbed on a sum-of-sinusoids trajectory: AIC against u-AIC"
STUDY = Study(
    name="disturbance",
    help="joints 1-4 follow a sum of sinusoids while the scripted person pushes, pulls and holds",
    words="the same behavior is observed when the robot is disturbed while performing a complicated "
    "trajectory",
    run=_run,
    claims=disturbance_claims,
    draw=lambda r, p: two_metric_bars(r, p, "tracking_rmse", "overshoot_rad", FIGURE_TITLE),
    caption="AIC and u-AIC on the disturbed trajectory: tracking RMSE of joints 1-4 (left) and the "
    "largest overshoot past the undisturbed run after the release (right); bars from zero. Look at the ratio "
    "of the two right-hand bars: the claim asks for the AIC's to be at least 5x the u-AIC's.",
    controllers=("aic", "uaic"),
)
