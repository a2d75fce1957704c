"""The Panda part of ``fgai reproduce``: :func:`panda_sections` runs the experiments of the
paper's "7-DOF Panda arm" section in MuJoCo, writes their figures, metrics and a short video
into the output folder, and returns the report's sections
(:class:`~factorgraph_ai.sims.report.Section`; the claims are judged in
:mod:`~factorgraph_ai.sims.panda.claims` and the studies, :mod:`~factorgraph_ai.sims.panda.studies`).

What it runs (seed 0, the paper's Panda tunings ``AIC(preset="paper-panda")`` and
``UAIC(preset="paper-panda")``, the experiments of :mod:`factorgraph_ai.sims.panda.experiments`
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
- :func:`factorgraph_ai.sims.panda.compare.compare` (every controller on tracking and
  interaction) -> ``panda_compare.csv``, ``panda_compare.json``; the three extension claims:
  the inverse-dynamics feed-forward lowers the tracking RMSE, smoothing lowers rms_jerk, the
  control cost lowers the effort, each against the plain u-AIC.

A claim is reported as it is measured (holds, FAILS or not comparable), with its ratio;
nothing is tuned to make it hold.

``quick=True`` (``fgai reproduce --quick``): tracking and collision run for 6 s, the
interaction on a compressed script (push 0.5-1.5 s, pull 2-3 s, hold 3.5-5.5 s, 8 s in all),
compare runs only u-AIC, u-AIC + smoothing and u-AIC + control cost (so the feed-forward claim
is not comparable), and the video is 1 s long. The report says so.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from factorgraph_ai.files import write_json, write_text
from factorgraph_ai.models import CONTROLLERS, make_controller
from factorgraph_ai.provenance import stamp

from ..report import Figure, Section
from .claims import extension_claims, interaction_claim, tracking_claim
from .compare import COMPARE_UNITS, compare, compare_table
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
from .model import TORQUE_LIMITS, TRACKING_BASE_POSE, load_panda
from .run import Experiment, run
from .studies import STUDIES
from .tables import collision_table, interaction_table, tracking_table
from .video import render_video

__all__ = [
    "panda_sections",
    "panda_experiment_sections",
    "panda_study_sections",
    "FULL",
    "QUICK",
    "QUICK_COMPARE_CONTROLLERS",
]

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


# --------------------------------------------------------------------------- helpers


def _jsonable(x: Any) -> Any:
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


def _torque_limits_text() -> str:
    """Franka's torque limits as the report writes them: each distinct value of TORQUE_LIMITS once,
    in joint order, joined by a slash."""
    return "/".join(f"{limit:g}" for limit in dict.fromkeys(TORQUE_LIMITS.tolist()))


def _run_each(makers: dict, experiment: Experiment, metrics: Callable[[dict], dict]) -> tuple[dict, dict]:
    """Run every controller through one experiment: (trajectories, metrics) by title."""
    runs = {title: run(make(), experiment, seed=0) for title, make in makers.items()}
    return runs, {title: metrics(traj) for title, traj in runs.items()}


def _controllers() -> dict:
    """The report's two controllers by their table titles, with the paper's Panda tunings."""
    return {
        CONTROLLERS[name].title: (lambda name=name: make_controller(name, "panda"))
        for name in ("aic", "uaic")
    }


@dataclass(frozen=True)
class _ReportRun:
    """What every section needs: the output folder, quick or full, the controllers, the clock."""

    out: Path
    quick: bool
    makers: dict
    start: float = field(default_factory=time.perf_counter)

    @property
    def settings(self) -> dict:
        return QUICK if self.quick else FULL

    @property
    def run_settings(self) -> dict:
        """The settings every experiment's JSON record ends with."""
        return dict(noise_q=NOISE_Q, noise_dq=NOISE_DQ, seed=0, quick=self.quick)

    def progress(self, step: str) -> None:
        print(f"  [panda {time.perf_counter() - self.start:5.1f} s] {step}", flush=True)


# --------------------------------------------------------------------------- the sections


def panda_sections(out: Path, quick: bool = False) -> list[Section]:
    """Run the Panda experiments, write their files into ``out`` and return the report's sections."""
    report = _report_run(out, quick)
    sections = [*_experiment_sections(report), *_studies_sections(report)]
    sections.append(_closing_section(report, "the experiments and the studies"))
    report.progress("done")
    return sections


def panda_experiment_sections(out: Path, quick: bool = False) -> list[Section]:
    """The first half of :func:`panda_sections` (its heading, tracking, interaction, collision and
    the comparison), so that ``fgai reproduce`` can run the halves side by side."""
    report = _report_run(out, quick)
    sections = _experiment_sections(report)
    report.progress("done: the experiments")
    return sections


def panda_study_sections(out: Path, quick: bool = False) -> list[Section]:
    """The second half of :func:`panda_sections`: the studies and the files' links."""
    report = _report_run(out, quick)
    sections = _studies_sections(report)
    sections.append(_closing_section(report, "the studies (the experiments ran as a part of their own)"))
    report.progress("done: the studies")
    return sections


def _report_run(out: Path, quick: bool) -> _ReportRun:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return _ReportRun(out, quick, _controllers())


def _experiment_sections(report: _ReportRun) -> list[Section]:
    return [
        _intro_section(report.quick),
        _tracking_section(report),
        _interaction_section(report),
        _collision_section(report),
        _compare_section(report),
    ]


def _intro_section(quick: bool) -> Section:
    """The section heading, how the runs are set up and, in quick mode, what is cut short."""
    section = Section("Panda (7-DOF) in MuJoCo").add(
        "The paper's real-robot experiments, reproduced in simulation: the built-in Panda MJCF (Franka's DH "
        "kinematics, Gaz et al.'s identified inertias), torque control at 1 kHz, gravity compensated by "
        "MuJoCo (`gravcomp`, as the robot's torque interface does), torques clipped at "
        f"{_torque_limits_text()} N m, sensor noise "
        f'{NOISE_Q:g} rad / {NOISE_DQ:g} rad/s. Controllers: `AIC(preset="paper-panda")` and '
        '`UAIC(preset="paper-panda")` (the paper\'s Panda tunings), seed 0. Each claim is reported as '
        "measured; nothing was tuned to make it hold."
    )
    if quick:
        section.add(
            "**Quick mode**: tracking and collision run for 6 s, the interaction on a compressed script "
            "(push 0.5-1.5 s, pull 2-3 s, hold 3.5-5.5 s, 8 s), the comparison runs only "
            f"{', '.join(QUICK_COMPARE_CONTROLLERS)} (the feed-forward claim is not comparable), the video "
            "is 1 s long. Run `fgai reproduce` without `--quick` for the full experiments."
        )
    return section


# ---- 1. tracking


def _tracking_section(report: _ReportRun) -> Section:
    """Joint 1 follows 0.3 cos t: figure, JSON record, metrics table and the paper's claim."""
    exp = tracking_experiment((1,), **report.settings["tracking"])
    report.progress(f"tracking, joint 1 follows 0.3 cos t ({exp.T:.1f} s): AIC, u-AIC")
    runs, metrics = _run_each(report.makers, exp, tracking_metrics)
    draw_tracking_figure(runs, report.out / "panda_tracking.png")
    claim = tracking_claim(metrics)
    _write_tracking_json(report, exp, metrics, claim.as_dict())
    return Section("Reference tracking (joint 1)", 3).add(
        Figure(
            "panda_tracking.png",
            f"Joint 1 following 0.3 cos t, AIC and u-AIC, the whole {exp.T:.1f} s run (the paper plots the "
            "response after the controllers have run for 4 s: the dashed line). Top: reference (dotted), "
            "position and belief; bottom: the tracking error q - q_ref and the belief error mu - q. Look "
            "for the AIC's position lagging the reference by a steady amount while the u-AIC's sits on it.",
            alt="Panda tracking: joint 1, AIC and u-AIC",
        ),
        "Metrics of joint 1:",
        tracking_table(metrics),
        claim,
    )


def _write_tracking_json(report: _ReportRun, exp: Experiment, metrics: dict, claim: dict) -> None:
    experiment = dict(
        joints=list(exp.info["joints"]),
        T=exp.T,
        amplitude=exp.info["amplitude"],
        frequency=exp.info["frequency"],
        base_pose=TRACKING_BASE_POSE,
        **report.run_settings,
    )
    record = dict(experiment=experiment, metrics_per_joint=metrics, claim=claim)
    write_json(report.out / "panda_tracking.json", stamp(_jsonable(record), seed=0))


# ---- 2. interaction


def _interaction_section(report: _ReportRun) -> Section:
    """Push, pull, hold, let go: figure, JSON record, the AIC's video, metrics table and claim."""
    exp = interaction_experiment(**report.settings["interaction"])
    report.progress(f"interaction, push / pull / hold ({exp.T:.1f} s): AIC, u-AIC")
    runs, metrics = _run_each(report.makers, exp, lambda traj: interaction_metrics(traj, exp))
    draw_interaction_figure(runs, report.out / "panda_interaction.png")
    claim = interaction_claim(metrics)
    _write_interaction_json(report, exp, runs["AIC"], metrics, claim.as_dict())
    section = Section("Interaction (joint 3)", 3)
    section.add(*_interaction_intro(exp.info), interaction_table(metrics), claim)
    return section.add(*_interaction_video(report, runs["AIC"], exp.T))


def _write_interaction_json(
    report: _ReportRun, exp: Experiment, aic_run: dict, metrics: dict, claim: dict
) -> None:
    info = exp.info
    experiment = dict(
        T=exp.T,
        q_set=exp.q0,
        link=info["link"],
        force_N=info["force"],
        push=info["push"],
        pull=info["pull"],
        hold=info["hold"],
        hold_offset=info["hold_offset"],
        windows=interaction_windows(aic_run),
        **report.run_settings,
    )
    record = dict(experiment=experiment, metrics_per_joint=metrics, claim=claim)
    write_json(report.out / "panda_interaction.json", stamp(_jsonable(record), seed=0))


def _interaction_intro(info: dict) -> list[Any]:
    """The figure and what the scripted person does, from the experiment's info."""
    return [
        Figure(
            "panda_interaction.png",
            "Joint 3 of AIC and u-AIC while a scripted person pushes, pulls and holds the arm (orange: "
            "the interaction windows). Top: set point, position and belief; bottom: the commanded torque. "
            "Look at the moment the hold ends: the AIC swings far past the set point, the u-AIC returns "
            "with a small overshoot.",
            alt="Panda interaction: joint 3, AIC and u-AIC",
        ),
        f"A scripted person pushes link {info['link']} with {np.linalg.norm(info['force']):.0f} N "
        f"({info['push'][0]:g}-{info['push'][1]:g} s), pulls it ({info['pull'][0]:g}-{info['pull'][1]:g} s), "
        f"moves joint 3 by {info['hold_offset'][2]:g} rad and holds the arm there "
        f"({info['hold'][0]:g}-{info['hold'][1]:g} s), then lets go. "
        "Metrics of joint 3 (overshoot: after the release, past the set point on the side opposite to the "
        "hold):",
    ]


def _interaction_video(report: _ReportRun, aic_run: dict, T: float) -> list[Any]:
    """Render the AIC's interaction run to a GIF; return the items that show it."""
    vid = report.settings["video"]
    report.progress(
        f"video of the AIC's interaction run ({vid['seconds']:g} s at {vid['fps']} fps, "
        f"{vid['width']}x{vid['height']})"
    )
    gif = render_video(
        aic_run,
        load_panda("builtin"),
        report.out / "panda_interaction_aic.gif",
        fps=vid["fps"],
        seconds=vid["seconds"],
        width=vid["width"],
        height=vid["height"],
        t_range=vid["t_range"],
    )
    span = (0.0, T) if vid["t_range"] is None else vid["t_range"]
    speed = (span[1] - span[0]) / vid["seconds"]
    return [
        Figure(
            gif.name,
            f"The AIC's run as a video ({vid['seconds']:g} s, {speed:.3g}x real time, "
            f"t = {span[0]:g}-{span[1]:g} s). Red arrow: the applied force, green ball: the arm is held, "
            "translucent blue: the set point; look for the arm's distance from the blue ghost.",
            alt="AIC interaction video",
        )
    ]


# ---- 3. collision


def _collision_section(report: _ReportRun) -> Section:
    """A step reach with a post in the way: figure, JSON record and Table I-style metrics."""
    exp = collision_experiment(**report.settings["collision"])
    report.progress(f"collision, step reach with a post in the way ({exp.T:.1f} s): AIC, u-AIC")
    runs, metrics = _run_each(report.makers, exp, lambda traj: collision_metrics(traj, exp))
    draw_collision_figure(runs, report.out / "panda_collision.png")
    _write_collision_json(report, exp, metrics)
    w0, w1 = exp.info["obstacle_window"]
    return Section("Collision (an obstacle in the path of a step reach)", 3).add(
        Figure(
            "panda_collision.png",
            f"Joint 1 of AIC and u-AIC reaching a step goal with a post in the forearm's path from {w0:g} s "
            f"to {w1:g} s (orange). Look at what each controller does once the post is removed: how far it "
            "overshoots the goal and how soon it settles.",
            alt="Panda step reach with an obstacle: joint 1, AIC and u-AIC",
        ),
        f"Not a figure of the paper: a Table I-style check on the Panda. A step reach (joint 1 by -0.8 rad, "
        f"joints 2 and 4 by 0.1 and 0.2 rad), {exp.T:g} s. Settling on joint {metrics['AIC']['joint']} "
        "(0.5 % band); t_s is the settling time after the obstacle appears (T - t_c when it never settles).",
        collision_table(metrics),
    )


def _write_collision_json(report: _ReportRun, exp: Experiment, metrics: dict) -> None:
    info = exp.info
    experiment = dict(
        T=exp.T,
        q_start=exp.q0,
        goal=info["goal"],
        obstacle_window=info["obstacle_window"],
        obstacle_pos=info["obstacle_pos"],
        obstacle_size=info["obstacle_size"],
        **report.run_settings,
    )
    write_json(
        report.out / "panda_collision.json",
        stamp(_jsonable(dict(experiment=experiment, metrics=metrics)), seed=0),
    )


# ---- 4. compare


def _compare_section(report: _ReportRun) -> Section:
    """Every controller (quick: three) on tracking and interaction, and the three extension claims."""
    names = report.settings["compare_controllers"]
    report.progress(
        "compare: "
        + ("every controller" if names is None else ", ".join(names))
        + " on tracking and interaction (defaults)"
    )
    result = compare(seed=0) if names is None else compare(seed=0, controllers=tuple(names))
    rows = result["rows"]
    claims = extension_claims(rows)
    record = dict(
        result,
        controllers=list(rows),
        quick=report.quick,
        units=COMPARE_UNITS,
        claims=[c.as_dict() for c in claims],
    )
    write_json(report.out / "panda_compare.json", stamp(_jsonable(record), seed=0))
    table = compare_table(result)
    write_text(report.out / "panda_compare.csv", table.csv())
    return Section("Controller comparison", 3).add(
        "`compare()` of `fgai panda compare`: each controller on the default tracking and interaction runs. "
        "tracking_rmse: joint-1 RMSE over t >= 4 s; rms_jerk: joint-1 RMS of the commanded torque's rate "
        "(tracking); effort: mean of u^2 over ticks and joints (interaction); overshoot: the largest "
        "overshoot of any joint after the release; peak_torque: the largest |u| during the hold."
        + ("" if names is None else f" **Quick mode: only {', '.join(names)}.**"),
        table,
        "The u-AIC's extensions, each against the plain u-AIC:",
        claims,
    )


# ---- 5. the studies


def _studies_sections(report: _ReportRun) -> list[Section]:
    """Each study of :data:`~factorgraph_ai.sims.panda.studies.STUDIES`: its JSON, figure and claims."""
    sections = [
        Section("The paper's claims, study by study", 3).add(
            "Each `fgai panda <study> --json PATH --plot PATH` (here seed 0"
            + (", **quick mode**: short runs, fewer values" if report.quick else "")
            + "); the criterion is fixed beside each claim in its module of `sims/panda/studies/`."
        )
    ]
    for name, study in STUDIES.items():
        report.progress(f"study {name}: {study.help}")
        result = study.run(0, report.quick)
        write_json(report.out / f"panda_{name}.json", stamp(_jsonable(result), seed=0))
        study.draw(result, report.out / f"panda_{name}.png")
        sections.append(
            Section(name, 4).add(
                Figure(f"panda_{name}.png", study.caption, alt=name),
                f'The paper: "{study.words}". Measured ([panda_{name}.json](panda_{name}.json)):',
                study.claims(result),
            )
        )
    return sections


def _closing_section(report: _ReportRun, what: str) -> Section:
    """Links to the files the section wrote, and how long ``what`` took."""
    return Section("Panda files", 3).add(
        "Files: [panda_tracking.json](panda_tracking.json), "
        "[panda_interaction.json](panda_interaction.json), "
        "[panda_collision.json](panda_collision.json), [panda_compare.csv](panda_compare.csv), "
        "[panda_compare.json](panda_compare.json).",
        f"Panda time: {time.perf_counter() - report.start:.1f} s for {what}.",
    )
