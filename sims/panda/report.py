"""The Panda part of ``fgai reproduce``: :func:`panda_sections` runs the experiments of the
paper's "7-DOF Panda arm" section in MuJoCo, writes their figures, metrics and a short video
into the output folder, and returns the report's markdown lines.

What it runs (seed 0, the paper's Panda tunings ``AIC(preset="paper-panda")`` and
``UAIC(preset="paper-panda")``, the experiments of :mod:`factorgraph_ai.sims.panda_experiments`
with their default settings):

- tracking (joint 1 follows 0.3 cos t) for AIC and u-AIC -> ``panda_tracking.png``,
  ``panda_tracking.json``; claim: "AIC does not converge to the reference, u-AIC tracks it",
  measured as the ratio of the joint-1 RMSE over t >= 4 s, AIC / u-AIC;
- interaction (push, pull, hold, let go) for AIC and u-AIC -> ``panda_interaction.png``,
  ``panda_interaction.json``, ``panda_interaction_aic.gif``; claim: "AIC overshoots much more
  than the u-AIC after the interaction", measured as the ratio of the joint-3 overshoot
  after the release, AIC / u-AIC;
- collision (a step reach with a post in the way) for AIC and u-AIC -> ``panda_collision.png``,
  ``panda_collision.json``;
- :func:`factorgraph_ai.sims.panda_cli.compare` (every controller on tracking and
  interaction) -> ``panda_compare.csv``, ``panda_compare.json``; the three extension claims:
  the inverse-dynamics feed-forward lowers the tracking RMSE, smoothing lowers rms_jerk, the
  control cost lowers the effort, each against the plain u-AIC.

A claim is reported as it is measured ("holds" or "FAILS"), with its ratio; nothing is tuned
to make it hold. The two paper claims hold when the ratio is at least :data:`CLAIM_RATIO`;
an extension claim holds when its ratio to the plain u-AIC is below 1.

``quick=True`` (``fgai reproduce --quick``): tracking and collision run for 6 s, the
interaction on a compressed script (push 0.5-1.5 s, pull 2-3 s, hold 3.5-5.5 s, 8 s in all),
compare runs only u-AIC, u-AIC + smoothing and u-AIC + control cost (so the feed-forward claim
is not measured), and the video is 1 s long. The report says so.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from factorgraph_ai.files import write_json, write_text
from factorgraph_ai.models import CONTROLLERS, make_controller

from .compare import compare
from .experiments import (
    NOISE_DQ,
    NOISE_Q,
    collision_experiment,
    collision_metrics,
    interaction_experiment,
    interaction_metrics,
    tracking_experiment,
    tracking_metrics,
)
from .figures import draw_collision_figure, draw_interaction_figure, draw_tracking_figure, interaction_windows
from .model import TRACKING_BASE_POSE, load_panda
from .run import run
from .video import render_video

__all__ = [
    "panda_sections",
    "CLAIM_RATIO",
    "FULL",
    "QUICK",
    "tracking_claim",
    "interaction_claim",
    "extension_claims",
]

#: The AIC/u-AIC ratio at which "much more" / "does not converge, tracks it" count as holding.
CLAIM_RATIO = 5.0
#: The column order of the comparison table (keys of compare()'s rows).
COMPARE_COLUMNS = ("tracking_rmse", "rms_jerk", "effort", "overshoot_rad", "peak_torque")
COMPARE_UNITS = {
    "tracking_rmse": "rad",
    "rms_jerk": "N m/s",
    "effort": "N^2 m^2",
    "overshoot_rad": "rad",
    "peak_torque": "N m",
}
QUICK_COMPARE_CONTROLLERS = ("uaic", "uaic-smooth", "uaic-cc")

#: Settings of a full run (the experiments' defaults) and of ``--quick``.
FULL = dict(
    tracking=dict(),
    interaction=dict(),
    collision=dict(),
    compare_controllers=None,
    video=dict(seconds=3.0, fps=30, width=320, height=240, t_range=None),
)
QUICK = dict(
    tracking=dict(T=6.0),
    interaction=dict(T=8.0, push=(0.5, 1.5), pull=(2.0, 3.0), hold=(3.5, 5.5)),
    collision=dict(T=6.0),
    compare_controllers=QUICK_COMPARE_CONTROLLERS,
    video=dict(seconds=1.0, fps=30, width=320, height=240, t_range=(0.0, 3.0)),
)


# --------------------------------------------------------------------------- claims


def _aic_over_uaic_claim(metrics: dict, key: str, joint: int, claim: str, measure: str) -> dict:
    """The ratio AIC / u-AIC of ``metrics[...][key]`` on ``joint`` (1-based), against CLAIM_RATIO."""
    a, u = (float(np.asarray(metrics[k][key])[joint - 1]) for k in ("AIC", "u-AIC"))
    ratio = a / u if u > 0 else math.inf
    return dict(
        claim=claim,
        measure=f"{measure}, AIC / u-AIC",
        aic=a,
        uaic=u,
        ratio=ratio,
        criterion=f">= {CLAIM_RATIO:g}",
        holds=bool(ratio >= CLAIM_RATIO),
    )


def tracking_claim(metrics: dict, joint: int = 1) -> dict:
    """AIC / u-AIC RMSE of ``joint`` over t >= 4 s; ``metrics`` maps "AIC" and "u-AIC" to tracking metrics."""
    return _aic_over_uaic_claim(
        metrics,
        "rmse_after_4s",
        joint,
        "AIC does not converge to the reference, u-AIC tracks it",
        f"tracking RMSE of joint {joint} over t >= 4 s",
    )


def interaction_claim(metrics: dict, joint: int = 3) -> dict:
    """AIC / u-AIC overshoot of ``joint`` after the release; ``metrics``: "AIC", "u-AIC" -> interaction metrics."""
    return _aic_over_uaic_claim(
        metrics,
        "overshoot_rad",
        joint,
        "AIC overshoots much more than the u-AIC after the interaction",
        f"overshoot of joint {joint} after the release",
    )


def extension_claims(rows: dict) -> list[dict]:
    """The three extension claims from compare()'s rows; one entry per claim, measured or not."""
    specs = (
        (
            "uaic-ff",
            "tracking_rmse",
            "the inverse-dynamics feed-forward lowers the tracking RMSE vs the plain u-AIC",
        ),
        ("uaic-smooth", "rms_jerk", "smoothing lowers rms_jerk vs the plain u-AIC"),
        ("uaic-cc", "effort", "the control cost lowers the effort vs the plain u-AIC"),
    )
    found = []
    for name, key, text in specs:
        entry = dict(claim=text, controller=name, metric=key, criterion="< 1")
        if name in rows and "uaic" in rows:
            base, value = float(rows["uaic"][key]), float(rows[name][key])
            ratio = value / base if base > 0 else math.inf
            side = {
                k: float(rows[name][k]) / float(rows["uaic"][k])
                for k in COMPARE_COLUMNS
                if k != key and float(rows["uaic"][k]) > 0
            }
            entry.update(
                measured=True, uaic=base, value=value, ratio=ratio, holds=bool(ratio < 1.0), other_ratios=side
            )
        else:
            entry.update(measured=False, holds=None)
        found.append(entry)
    return found


# --------------------------------------------------------------------------- helpers


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None  # strict JSON: NaN and inf become null
    return x


def _verdict(holds) -> str:
    return "not measured" if holds is None else ("holds" if holds else "FAILS")


def _g(x, digits: int = 4) -> str:
    x = float(x)
    return "nan" if not math.isfinite(x) else f"{x:.{digits}g}"


def _run_each(makers: dict, experiment, metrics):
    """Run every controller through one experiment: (trajectories, metrics) by title."""
    runs = {title: run(make(), experiment, seed=0) for title, make in makers.items()}
    return runs, {title: metrics(traj) for title, traj in runs.items()}


def _controllers():
    """The report's two controllers by their table titles, with the paper's Panda tunings."""
    return {
        CONTROLLERS[name].title: (lambda name=name: make_controller(name, "panda"))
        for name in ("aic", "uaic")
    }


# --------------------------------------------------------------------------- the sections


def panda_sections(out: Path, quick: bool = False) -> list[str]:
    """Run the Panda experiments, write their files into ``out`` and return markdown lines."""

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = QUICK if quick else FULL
    start = time.perf_counter()

    def progress(step: str) -> None:
        print(f"  [panda {time.perf_counter() - start:5.1f} s] {step}", flush=True)

    panda = load_panda("builtin")
    makers = _controllers()
    lines = [
        "## Panda (7-DOF) in MuJoCo",
        "",
        "The paper's real-robot experiments, reproduced in simulation: the built-in Panda MJCF (Franka's DH "
        "kinematics, Gaz et al.'s identified inertias), torque control at 1 kHz, gravity compensated by MuJoCo "
        "(`gravcomp`, as the robot's torque interface does), torques clipped at 87/12 N m, sensor noise "
        f'{NOISE_Q:g} rad / {NOISE_DQ:g} rad/s. Controllers: `AIC(preset="paper-panda")` and '
        '`UAIC(preset="paper-panda")` (the paper\'s Panda tunings), seed 0. Each claim is reported as measured; '
        "nothing was tuned to make it hold.",
        "",
    ]
    if quick:
        lines += [
            "**Quick mode**: tracking and collision run for 6 s, the interaction on a compressed script "
            "(push 0.5-1.5 s, pull 2-3 s, hold 3.5-5.5 s, 8 s), the comparison runs only "
            f"{', '.join(QUICK_COMPARE_CONTROLLERS)} (the feed-forward claim is not measured), the video "
            "is 1 s long. Run `fgai reproduce` without `--quick` for the full experiments.",
            "",
        ]

    # ---- 1. tracking
    exp = tracking_experiment((1,), **cfg["tracking"])
    progress(f"tracking, joint 1 follows 0.3 cos t ({exp.T:.1f} s): AIC, u-AIC")
    track, track_m = _run_each(makers, exp, lambda traj: tracking_metrics(traj))
    draw_tracking_figure(track, out / "panda_tracking.png")
    claim_t = tracking_claim(track_m)
    write_json(
        out / "panda_tracking.json",
        _jsonable(
            dict(
                experiment=dict(
                    joints=list(exp.info["joints"]),
                    T=exp.T,
                    amplitude=exp.info["amplitude"],
                    frequency=exp.info["frequency"],
                    base_pose=TRACKING_BASE_POSE,
                    noise_q=NOISE_Q,
                    noise_dq=NOISE_DQ,
                    seed=0,
                    quick=quick,
                ),
                metrics_per_joint=track_m,
                claim=claim_t,
            )
        ),
    )
    lines += [
        "### Reference tracking (joint 1)",
        "",
        "![Panda tracking: joint 1, AIC and u-AIC](panda_tracking.png)",
        "",
        f"The whole {exp.T:.1f} s run; the paper plots the response after the controllers have run for 4 s "
        "(dashed line). Metrics of joint 1:",
        "",
        "| controller | RMSE q - q_ref, t >= 4 s [rad] | RMSE mu - q [rad] | peak torque [N m] | rms jerk [N m/s] |",
        "| --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {title} | {_g(m['rmse_after_4s'][0])} | {_g(m['rmse_belief'][0])} | {_g(m['peak_torque'][0])} | "
        f"{_g(m['rms_jerk'][0])} |"
        for title, m in track_m.items()
    ]
    lines += [
        "",
        f"- **{_verdict(claim_t['holds'])}**: {claim_t['claim']}: {claim_t['measure']} = "
        f"**{claim_t['ratio']:.3g}** (criterion {claim_t['criterion']}).",
        "",
    ]

    # ---- 2. interaction
    exp_i = interaction_experiment(**cfg["interaction"])
    progress(f"interaction, push / pull / hold ({exp_i.T:.1f} s): AIC, u-AIC")
    inter, inter_m = _run_each(makers, exp_i, lambda traj: interaction_metrics(traj, exp_i))
    draw_interaction_figure(inter, out / "panda_interaction.png")
    claim_i = interaction_claim(inter_m)
    info = exp_i.info
    write_json(
        out / "panda_interaction.json",
        _jsonable(
            dict(
                experiment=dict(
                    T=exp_i.T,
                    q_set=exp_i.q0,
                    link=info["link"],
                    force_N=info["force"],
                    push=info["push"],
                    pull=info["pull"],
                    hold=info["hold"],
                    hold_offset=info["hold_offset"],
                    windows=interaction_windows(inter["AIC"]),
                    noise_q=NOISE_Q,
                    noise_dq=NOISE_DQ,
                    seed=0,
                    quick=quick,
                ),
                metrics_per_joint=inter_m,
                claim=claim_i,
            )
        ),
    )
    vid = cfg["video"]
    progress(
        f"video of the AIC's interaction run ({vid['seconds']:g} s at {vid['fps']} fps, "
        f"{vid['width']}x{vid['height']})"
    )
    gif = render_video(
        inter["AIC"],
        panda,
        out / "panda_interaction_aic.gif",
        fps=vid["fps"],
        seconds=vid["seconds"],
        width=vid["width"],
        height=vid["height"],
        t_range=vid["t_range"],
    )
    span = (0.0, exp_i.T) if vid["t_range"] is None else vid["t_range"]
    speed = (span[1] - span[0]) / vid["seconds"]
    lines += [
        "### Interaction (joint 3)",
        "",
        "![Panda interaction: joint 3, AIC and u-AIC](panda_interaction.png)",
        "",
        f"A scripted person pushes link {info['link']} with {np.linalg.norm(info['force']):.0f} N "
        f"({info['push'][0]:g}-{info['push'][1]:g} s), pulls it ({info['pull'][0]:g}-{info['pull'][1]:g} s), "
        f"moves joint 3 by {info['hold_offset'][2]:g} rad and holds the arm there "
        f"({info['hold'][0]:g}-{info['hold'][1]:g} s), then lets go (orange: the interaction windows). "
        "Metrics of joint 3 (overshoot: after the release, past the set point on the side opposite to the "
        "hold):",
        "",
        "| controller | overshoot [rad] | largest overshoot of any joint [rad] | peak torque during the hold "
        "[N m] | deviation push / pull [rad] | final error [rad] | time at a torque limit, any joint [s] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {title} | {_g(m['overshoot_rad'][2])} | {_g(np.max(m['overshoot_rad']))} | "
        f"{_g(m['peak_torque_hold'][2])} | {_g(m['deviation_push_rad'][2])} / {_g(m['deviation_pull_rad'][2])} | "
        f"{_g(m['final_error_rad'][2])} | {_g(np.max(m['time_at_limit_s']), 3)} |"
        for title, m in inter_m.items()
    ]
    lines += [
        "",
        f"- **{_verdict(claim_i['holds'])}**: {claim_i['claim']}: {claim_i['measure']} = "
        f"**{claim_i['ratio']:.3g}** (criterion {claim_i['criterion']}).",
        "",
        f"The AIC's run as a video ({vid['seconds']:g} s, {speed:.3g}x real time, t = {span[0]:g}-{span[1]:g} s; "
        "red arrow: the applied force, green ball: the arm is held, translucent blue: the set point):",
        "",
        f"![AIC interaction video]({gif.name})",
        "",
    ]

    # ---- 3. collision
    exp_c = collision_experiment(**cfg["collision"])
    progress(f"collision, step reach with a post in the way ({exp_c.T:.1f} s): AIC, u-AIC")
    coll, coll_m = _run_each(makers, exp_c, lambda traj: collision_metrics(traj, exp_c))
    draw_collision_figure(coll, out / "panda_collision.png")
    ci = exp_c.info
    write_json(
        out / "panda_collision.json",
        _jsonable(
            dict(
                experiment=dict(
                    T=exp_c.T,
                    q_start=exp_c.q0,
                    goal=ci["goal"],
                    obstacle_window=ci["obstacle_window"],
                    obstacle_pos=ci["obstacle_pos"],
                    obstacle_size=ci["obstacle_size"],
                    noise_q=NOISE_Q,
                    noise_dq=NOISE_DQ,
                    seed=0,
                    quick=quick,
                ),
                metrics=coll_m,
            )
        ),
    )
    w0, w1 = ci["obstacle_window"]
    lines += [
        "### Collision (an obstacle in the path of a step reach)",
        "",
        "![Panda step reach with an obstacle: joint 1, AIC and u-AIC](panda_collision.png)",
        "",
        f"Not a figure of the paper: a Table I-style check on the Panda. A step reach (joint 1 by -0.8 rad, "
        f"joints 2 and 4 by 0.1 and 0.2 rad) with a box post in the forearm's path from {w0:g} s to {w1:g} s; "
        f"{exp_c.T:g} s. Settling on joint {coll_m['AIC']['joint']} (0.5 % band); t_s is the settling time "
        "after the obstacle appears (T - t_c when it never settles).",
        "",
        "| controller | e_ss [rad] | settled | t_s [s] | overshoot [%] | RMSE mu - q [rad] | contact time [s] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {title} | {_g(m['e_ss'])} | {'yes' if m['settled'] else 'no'} | {_g(m['t_s'])} | "
        f"{_g(m['overshoot_pct'])} | {_g(m['rmse_belief'])} | {_g(m['contact_time_s'], 3)} |"
        for title, m in coll_m.items()
    ]
    lines += [""]

    # ---- 4. compare
    names = cfg["compare_controllers"]
    progress(
        "compare: "
        + ("every controller" if names is None else ", ".join(names))
        + " on tracking and interaction (defaults)"
    )
    result = compare(seed=0) if names is None else compare(seed=0, controllers=tuple(names))
    rows = result["rows"]
    ext = extension_claims(rows)
    write_json(
        out / "panda_compare.json",
        _jsonable(dict(result, controllers=list(rows), quick=quick, units=COMPARE_UNITS, claims=ext)),
    )
    csv = ["controller," + ",".join(COMPARE_COLUMNS)]
    csv += [f"{name}," + ",".join(repr(float(row[c])) for c in COMPARE_COLUMNS) for name, row in rows.items()]
    write_text(out / "panda_compare.csv", "\n".join(csv) + "\n")
    lines += [
        "### Controller comparison",
        "",
        "`compare()` of `fgai panda compare`: each controller on the default tracking and interaction runs. "
        "tracking_rmse: joint-1 RMSE over t >= 4 s; rms_jerk: joint-1 RMS of the commanded torque's rate "
        "(tracking); effort: mean of u^2 over ticks and joints (interaction); overshoot: the largest "
        "overshoot of any joint after the release; peak_torque: the largest |u| during the hold."
        + ("" if names is None else f" **Quick mode: only {', '.join(names)}.**"),
        "",
        "| controller | " + " | ".join(f"{c} [{COMPARE_UNITS[c]}]" for c in COMPARE_COLUMNS) + " |",
        "|" + " --- |" * (len(COMPARE_COLUMNS) + 1),
    ]
    lines += [
        f"| {name} | " + " | ".join(_g(row[c]) for c in COMPARE_COLUMNS) + " |" for name, row in rows.items()
    ]
    lines += ["", "The u-AIC's extensions, each against the plain u-AIC:", ""]
    for c in ext:
        if c["measured"]:
            side = ", ".join(f"{k} x{v:.3g}" for k, v in c["other_ratios"].items())
            lines.append(
                f"- **{_verdict(c['holds'])}**: {c['claim']}: {c['metric']} {c['controller']} / uaic = "
                f"**{c['ratio']:.3g}** (criterion {c['criterion']}); the other columns change by {side}."
            )
        else:
            lines.append(f"- **not measured** (quick mode): {c['claim']}.")
    lines += [
        "",
        "Files: [panda_tracking.json](panda_tracking.json), [panda_interaction.json](panda_interaction.json), "
        "[panda_collision.json](panda_collision.json), [panda_compare.csv](panda_compare.csv), "
        "[panda_compare.json](panda_compare.json).",
        "",
        f"Panda time: {time.perf_counter() - start:.1f} s.",
        "",
    ]
    progress("done")
    return lines
