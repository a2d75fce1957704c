"""The fault experiment's section of ``fgai reproduce``'s report."""

from __future__ import annotations

from pathlib import Path

from factorgraph_ai.files import write_json
from factorgraph_ai.provenance import stamp

from ..claims import not_comparable
from ..report import Figure, Section
from .experiment import claims, public, rows_table, run_faults
from .figures import draw_delay_curve, draw_residuals


def _panda_section(out: Path, quick: bool) -> Section:
    """The Panda's run (not in --quick, which stays fast: ``fgai faults --plant panda``)."""
    section = Section("Sensor faults on the Panda", level=3)
    if quick:
        return section.add(
            not_comparable(
                "the same claims on the Panda",
                "not run in --quick: `fgai faults --plant panda` runs it (about a minute)",
            )
        )
    result = run_faults("panda", 0)
    write_json(out / "faults_panda.json", stamp(public(result), seed=0))
    return section.add(claims(result), "Data: [faults_panda.json](faults_panda.json).", rows_table(result))


def faults_section(out: Path, quick: bool = False) -> list[Section]:
    """Run the 2-DOF fault experiment (its quick mode with ``quick``; the Panda's without it),
    write faults.json and the two figures into ``out``, and return the report's sections."""
    result = run_faults("analytic", 0, quick=quick)
    write_json(out / "faults.json", stamp(public(result), seed=0))
    draw_residuals(result, out / "faults_residuals.png")
    draw_delay_curve(result, out / "faults_delay_vs_false_alarms.png")
    th = result["threshold"]
    arm = Section("Sensor faults (2-DOF arm, encoders + camera; the Panda)" + (" (quick)" if quick else ""))
    arm.add(
        f"Threshold: moving sum over {th['window_ticks']} ticks of each sensor's eps' Pi eps against the "
        f"chi-square quantile for {th['false_alarm_rate_per_s']:g} false alarms per s; the same rule "
        "for both controllers (docs/faults.md). Data: [faults.json](faults.json).",
        rows_table(result),
        claims(result),
        f"u-AIC false alarms start at t = {result['rows']['u-AIC']['false_alarm_times_s']} s "
        "(the goal step is at t = 0).",
        Figure(
            "faults_residuals.png",
            "AIC (left) and u-AIC (right) on a bias of joint 1's encoder: each sensor's moving sum of "
            "eps' Pi eps over its threshold (log axis; dashed: the threshold, red: the fault's onset), and "
            "joint 1's position and belief below. Look for the faulty sensor's ratio crossing 1 soon after "
            "the onset while the healthy sensors' stay below it.",
            alt="residuals against thresholds",
        ),
        Figure(
            "faults_delay_vs_false_alarms.png",
            "Detection delay against the false-alarm rate as the threshold moves, per controller: the "
            "lower-left corner is better; look for the u-AIC's curve below the AIC's.",
            alt="detection delay against false-alarm rate",
        ),
    )
    return [arm, _panda_section(out, quick)]
