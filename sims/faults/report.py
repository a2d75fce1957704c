"""The fault experiment's section of ``fgai reproduce``'s report."""

from __future__ import annotations

from pathlib import Path

from factorgraph_ai.files import write_json
from factorgraph_ai.provenance import stamp

from .experiment import public, rows_table, run_faults
from .figures import draw_delay_curve, draw_residuals


def _markdown_rows(result: dict) -> list[str]:
    return rows_table(result).markdown().splitlines()


def _claims(result: dict, where: str) -> list[str]:
    return [
        f"- [{'holds' if c['holds'] else 'FAILS'}] {where}: {c['claim']}: {c['measured']}"
        for c in result["claims"]
    ]


def _panda_lines(out: Path, quick: bool) -> list[str]:
    """The Panda's run (not in --quick, which stays fast: ``fgai faults --plant panda``)."""
    if quick:
        return [
            "- [not run in --quick] the same on the Panda: `fgai faults --plant panda` (about a minute)",
            "",
        ]
    result = run_faults("panda", 0)
    write_json(out / "faults_panda.json", stamp(public(result), seed=0))
    return [
        *_claims(result, "Panda"),
        "",
        "Panda: [faults_panda.json](faults_panda.json).",
        "",
        *_markdown_rows(result),
        "",
    ]


def faults_section(out: Path, quick: bool = False) -> list[str]:
    """Run the 2-DOF fault experiment (its quick mode with ``quick``; the Panda's without it),
    write faults.json and the two figures into ``out``, and return the report's lines."""
    result = run_faults("analytic", 0, quick=quick)
    write_json(out / "faults.json", stamp(public(result), seed=0))
    draw_residuals(result, out / "faults_residuals.png")
    draw_delay_curve(result, out / "faults_delay_vs_false_alarms.png")
    th = result["threshold"]
    return [
        "## Sensor faults (2-DOF arm, encoders + camera; the Panda)" + (" (quick)" if quick else ""),
        "",
        f"Threshold: moving sum over {th['window_ticks']} ticks of each sensor's eps' Pi eps against the "
        f"chi-square quantile for {th['false_alarm_rate_per_s']:g} false alarms per s; the same rule "
        "for both controllers (docs/faults.md). Data: [faults.json](faults.json).",
        "",
        *_markdown_rows(result),
        "",
        *_claims(result, "2-DOF"),
        "",
        f"u-AIC false alarms start at t = {result['rows']['u-AIC']['false_alarm_times_s']} s "
        "(the goal step is at t = 0).",
        "",
        *_panda_lines(out, quick),
        "![residuals against thresholds](faults_residuals.png)",
        "",
        "![detection delay against false-alarm rate](faults_delay_vs_false_alarms.png)",
        "",
    ]
