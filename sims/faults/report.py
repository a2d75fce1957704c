"""The fault experiment's section of ``fgai reproduce``'s report: both goal schedules on the
2-DOF arm (and, without --quick, the Panda), every verdict, the window sweep, and precision
learning on both robots."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from factorgraph_ai.files import write_json
from factorgraph_ai.provenance import stamp

from .experiment import public, rows_table, run_faults
from .figures import draw_delay_curve, draw_residuals, draw_window_sweep
from .learning import learning_study

GOAL_NOTE = {
    "reference": "minimum-jerk reference (the claims are judged here)",
    "step": "Table I steps (the stress test)",
}


def _claims(result: dict, where: str) -> list[str]:
    return [
        f"- [{'holds' if c['holds'] else 'FAILS'}] {where}: {c['claim']}: {c['measured']}"
        for c in result["claims"]
    ]


def _rules_lines(result: dict) -> list[str]:
    out = []
    for kind, rules in result["rules"].items():
        parts = [
            f"{name} {r['false_alarms']} false alarms, alarm {100 * r['alarm_time_fraction']:.3g} % "
            f"of healthy time, {r['detected_fresh']} fresh detections"
            for name, r in rules.items()
        ]
        out.append(f"- {kind}: " + "; ".join(parts))
    return out


def _one(plant: str, goal: str, out: Path, quick: bool, where: str) -> list[str]:
    """One plant and goal schedule: run, write its JSON and figures, return its lines."""
    result = run_faults(plant, 0, quick=quick, goal=goal)
    suffix = ("" if plant == "analytic" else f"_{plant}") + ("" if goal == "reference" else f"_{goal}")
    write_json(out / f"faults{suffix}.json", stamp(public(result), seed=0))
    figures = [
        draw_residuals(result, out / f"faults_residuals{suffix}.png"),
        draw_delay_curve(result, out / f"faults_delay_vs_false_alarms{suffix}.png"),
        draw_window_sweep(result, out / f"faults_window_sweep{suffix}.png"),
    ]
    return [
        f"### {where}, {GOAL_NOTE[goal]}" + (" (quick)" if quick else ""),
        "",
        f"Data: [faults{suffix}.json](faults{suffix}.json); run {result['seconds']:.1f} s.",
        "",
        *rows_table(result).markdown().splitlines(),
        "",
        *_claims(result, f"{where}, {goal}"),
        "",
        "Rule variants (re-thresholded from the no-recovery run, same rate for both controllers):",
        *_rules_lines(result),
        "",
        *[f"![{p.stem}]({p.name})" for p in figures],
        "",
    ]


def _learning_lines(out: Path, quick: bool) -> list[str]:
    robots = ("arm",) if quick else ("arm", "panda")
    study = learning_study(robots, T=20.0)
    write_json(out / "faults_learning.json", stamp(study, seed=0))
    lines = ["### Precision learning with the paper presets (20 s, minimum-jerk reference)", ""]
    for robot in robots:
        rec = study[robot]["recovery"]
        lines += [
            f"- {robot}: recovery from {study['fault']} by learning: "
            + ", ".join(
                f"{kind} {r['rmse_no_learning']:.3g} -> {r['rmse_learning']:.3g} rad ({r['ratio']:.3g}x)"
                for kind, r in rec.items()
            )
        ]
    lines += [
        *[
            f"- [{'holds' if c['holds'] else 'FAILS'}] {c['claim']}: {c['measured']}"
            + ("" if c["holds"] else f" (cause: {c['cause']})")
            for c in study["claims"]
        ],
        "",
        "Data: [faults_learning.json](faults_learning.json).",
        "",
    ]
    return lines


def faults_section(
    out: Path, quick: bool = False, progress: Callable[[str], None] | None = None
) -> list[str]:
    """Run the fault experiments (2-DOF both schedules; the Panda's and its learning without
    ``quick``), write their JSON and figures into ``out``, and return the report's lines."""
    say = progress or (lambda _: None)
    lines = ["## Sensor faults (2-DOF arm, encoders + camera; the Panda)" + (" (quick)" if quick else ""), ""]
    lines += [
        "Thresholds: each sensor's eps' Pi eps per tick against the chi-square quantile for 1e-4 false "
        "alarms per s, the same for both controllers; isolation by the parity residuals (encoder vs "
        "tachometer r_B, camera vs kinematics r_A) and the reduced-model bank; exclusion after 0.2 s of "
        "confirmed isolation (docs/faults.md).",
        "",
    ]
    plants = [("analytic", "2-DOF")] + ([] if quick else [("panda", "Panda")])
    for plant, where in plants:
        for goal in ("reference", "step"):
            say(f"sensor faults: {where}, {goal} goals")
            lines += _one(plant, goal, out, quick, where)
    if quick:
        lines += ["- [not run in --quick] the Panda: `fgai faults --plant panda --goal both`", ""]
    say("sensor faults: precision learning with the paper presets")
    return lines + _learning_lines(out, quick)
