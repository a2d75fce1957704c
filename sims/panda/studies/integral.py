"""``fgai panda integral``: "faster convergence to zero steady-state error for the u-AIC can be
achieved through tuning of the integral action". Ki swept on the interaction run; after the
release, joint 3's settling time (0.5 % band of its distance to the set point at the release)
and its final error."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from factorgraph_ai.files import save_figure

from ...claims import Claim, judge
from ...figure_style import mark_unsettled, styled
from ...metrics import SETTLING_THRESHOLD, step_response_info
from ..controllers import panda_controller
from ..run import Experiment, run
from .base import Study, interaction
from .figures import figure

__all__ = ["KI_SWEEP", "integral_study", "integral_claims", "draw_integral", "STUDY"]

#: Ki of the u-AIC swept by :func:`integral_study` (the paper's 0.01 first).
KI_SWEEP = (0.01, 0.03, 0.1, 0.3, 1.0)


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
    exp = interaction(quick)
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


def integral_claims(r: dict) -> list[Claim]:
    """Holds when a larger Ki than the paper's 0.01 settles sooner and ends nearer the set point."""
    parts = [f"Ki {k:g}: t_s {t:.3g} s, e_ss {e:.3g} rad" for k, t, e in zip(r["Ki"], r["t_s"], r["e_ss"])]
    settled = sum(r["settled"])
    measured = (
        "; ".join(parts) + f"; {settled} of {len(r['Ki'])} settle within the 0.5 % band before the run ends "
        "(t_s = the rest of the run otherwise)"
    )
    cause = (
        ""
        if r["holds"]
        else "the integral clamp of +-200 lets a large Ki wind up during the hold, and that bias overshoots "
        "after the release"
    )
    return [
        judge(
            STUDY.words,
            bool(r["holds"]),
            measured,
            "a larger Ki settles sooner and nearer than the paper's 0.01",
            cause=cause,
        )
    ]


@styled
def draw_integral(result: dict, path: str | os.PathLike) -> Path:
    """Settling time and final error of joint 3 after the release, against Ki; a run that never
    settled is annotated "did not settle" instead of drawn at a placeholder time."""
    fig, (a, b) = figure(2, 4.4)
    settled = [t if ok else float("nan") for t, ok in zip(result["t_s"], result["settled"])]
    ceiling = max([float(t) for t in result["t_s"]] + [1e-3])
    mark_unsettled(a, result["Ki"], settled, ceiling)
    a.set_xscale("log")
    a.set_xlabel("integral gain Ki [N m/rad]")
    a.set_ylabel("settling time after the release [s]")
    a.set_title("settling time t_s")
    b.loglog(result["Ki"], result["e_ss"], "o-", color="tab:blue", label="u-AIC")
    b.set_xlabel("integral gain Ki [N m/rad]")
    b.set_ylabel("joint-3 final error [rad]")
    b.set_title("steady-state error e_ss")
    fig.suptitle("u-AIC on the Panda: the integral gain swept (interaction, joint 3)")
    return save_figure(fig, path)


STUDY = Study(
    name="integral",
    help="the u-AIC's Ki swept: settling time and final error after the interaction's release",
    words="faster convergence to zero steady-state error for the u-AIC can "
    "be achieved through tuning of the integral action",
    run=lambda seed, quick: integral_study(seed, quick),
    claims=integral_claims,
    draw=draw_integral,
    caption="The u-AIC's Ki swept (the paper's 0.01 first): joint 3's settling time after the "
    'interaction\'s release (left; a run that never settles is marked "did not settle") and '
    "its final error (right); Ki multiplies the per-tick sum of (goal - mu), as in the authors' code. "
    "Look for a Ki right of 0.01 that is lower in both panels.",
    controllers=("uaic",),
)
