"""The fault experiment's sections of ``fgai reproduce``'s report: both goal schedules on the
2-DOF arm (and, without --quick, the Panda), every verdict, the window sweep, and precision
learning with the paper presets."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from factorgraph_ai.files import write_json
from factorgraph_ai.provenance import stamp

from ..claims import Claim, not_comparable
from ..report import Figure, Section
from .experiment import claims, public, rows_table, run_fault_goals
from .figures import draw_delay_curve, draw_residuals, draw_window_sweep
from .learning import learning_claims, learning_study

GOAL_NOTE = {
    "reference": "minimum-jerk reference (the claims are judged here)",
    "step": "Table I steps (the stress test)",
}
INTRO = (
    "Thresholds: each sensor's eps' Pi eps per tick (the per-tick rule) against the chi-square "
    "quantile for 1e-4 false alarms per s, the same for both controllers; isolation by the parity "
    "residuals (encoder vs tachometer r_B, camera vs kinematics r_A) and the reduced-model bank; "
    "exclusion once an isolation has held for 0.2 s, never of a sensor the parity checks clear "
    "(docs/faults.md)."
)


def _rules_text(result: dict) -> str:
    lines = ["Rule variants, re-thresholded from the no-recovery run (same rate for both controllers):"]
    for kind, rules in result["rules"].items():
        parts = [
            f"{name} {r['false_alarms']} false alarms, alarm {100 * r['alarm_time_fraction']:.3g} % "
            f"of healthy time, {r['detected_fresh']} fresh detections"
            for name, r in rules.items()
        ]
        lines.append(f"- {kind}: " + "; ".join(parts))
    return "\n".join(lines)


def _figures(result: dict, out: Path, suffix: str) -> list[Figure]:
    files = (
        draw_residuals(result, out / f"faults_residuals{suffix}.png"),
        draw_delay_curve(result, out / f"faults_delay_vs_false_alarms{suffix}.png"),
        draw_window_sweep(result, out / f"faults_window_sweep{suffix}.png"),
    )
    captions = (
        "AIC (left) and u-AIC (right) on a bias of joint 1's encoder: each sensor's statistic over its "
        "threshold (log axis; dashed: the threshold, red: the onset), joint 1's position and belief "
        "below. Look for the faulty sensor's ratio crossing 1 soon after the onset.",
        "Detection delay against the false-alarm rate as the threshold moves (fresh exceedances after "
        "the onset only): the lower-left corner is better.",
        "False alarm events on the healthy runs against the residual rule's window, same stated rate: "
        "look for the u-AIC's at 0 and the AIC's falling with the window.",
    )
    return [Figure(f.name, c, alt=f.stem) for f, c in zip(files, captions)]


def _one(result: dict, plant: str, goal: str, out: Path, quick: bool, where: str) -> Section:
    """One plant and goal schedule's result: write its JSON and figures, return its section."""
    suffix = ("" if plant == "analytic" else f"_{plant}") + ("" if goal == "reference" else f"_{goal}")
    write_json(out / f"faults{suffix}.json", stamp(public(result), seed=0))
    section = Section(f"{where}, {GOAL_NOTE[goal]}" + (" (quick)" if quick else ""), level=3)
    return section.add(
        f"Data: [faults{suffix}.json](faults{suffix}.json); the runs of both goal schedules took "
        f"{result['seconds']:.1f} s together (one batch per controller).",
        rows_table(result),
        claims(result),
        _rules_text(result),
        *_figures(result, out, suffix),
    )


def _learning_section(out: Path, quick: bool) -> Section:
    section = Section("Precision learning with the paper presets (20 s, minimum-jerk reference)", level=3)
    if quick:  # six 20 s single-trial runs per robot: the full report's
        return section.add(
            not_comparable(
                "the seed's learned-variance claim and precision-learning recovery on both robots",
                "not run in --quick: `fgai reproduce` (without --quick) or `learning_study()` runs them",
            )
        )
    robots = ("arm", "panda")
    study = learning_study(robots, T=20.0)
    write_json(out / "faults_learning.json", stamp(study, seed=0))
    lines = []
    for robot in robots:
        rec = study[robot]["recovery"]
        parts = [
            f"{kind} {r['rmse_no_learning']:.3g} -> {r['rmse_learning']:.3g} rad" for kind, r in rec.items()
        ]
        lines.append(
            f"- {robot}, RMS of q - mu after {study['fault']}, without -> with learning: " + ", ".join(parts)
        )
    found: list[Claim] = learning_claims(study, robots)
    return section.add("\n".join(lines), found, "Data: [faults_learning.json](faults_learning.json).")


def faults_plant_sections(
    plant: str, out: Path, quick: bool = False, progress: Callable[[str], None] | None = None
) -> list[Section]:
    """One plant's fault experiments ("analytic": the 2-DOF arm, "panda"), both goal schedules:
    their sections (``fgai reproduce`` runs each plant as its own part, with its own label).
    ``quick`` runs the reference goals only, where the claims are judged; the step goals'
    stress test is named as not run (it doubles the runs, the bulk of ``--quick``'s time)."""
    say = progress or (lambda _: None)
    where = "2-DOF" if plant == "analytic" else "Panda"
    goals = ("reference",) if quick else ("reference", "step")
    say(f"sensor faults: {where}, {' and '.join(goals)} goals (one batch)")
    results = run_fault_goals(plant, 0, goals, quick=quick)
    sections = [_one(result, plant, goal, out, quick, where) for goal, result in results.items()]
    if quick:
        flag = "" if plant == "analytic" else " --plant panda"
        sections.append(
            Section(f"{where}, {GOAL_NOTE['step']} (quick)", level=3).add(
                not_comparable(
                    f"the {where} fault claims on step goals (the stress test)",
                    "not run in --quick: `fgai reproduce` (without --quick) or "
                    f"`fgai faults{flag} --goal step`",
                )
            )
        )
    return sections


def faults_learning_section(
    out: Path, quick: bool = False, progress: Callable[[str], None] | None = None
) -> Section:
    """Precision learning with the paper presets (not run in ``quick``)."""
    (progress or (lambda _: None))("sensor faults: precision learning with the paper presets")
    return _learning_section(out, quick)
