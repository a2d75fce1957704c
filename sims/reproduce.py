"""``fgai reproduce``: every result of the paper that this repository computes, into one
folder with a report. The run writes into a staging folder beside ``--out`` and swaps it into
place at the end (factorgraph_ai.files.staged_folder), so the folder always holds one whole
run: an interrupted run leaves the previous folder as it was, and a second run into the same
folder while one is under way fails at once with one line."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

import factorgraph_ai as fgai
from factorgraph_ai.files import staged_folder, write_json, write_text
from factorgraph_ai.models import AIC, UAIC, aic_graph, draw_blocks, uaic_graph
from factorgraph_ai.provenance import provenance, stamp

from .arm2dof import belief_at, draw_collision_figure, run_figure_case, run_table1, simulate
from .arm2dof.figure import COLLISION, GOAL, PAPER_BELIEF_AT_4S
from .arm2dof.table1 import claims, format_table, table1_table, write_csv
from .faults.report import faults_section
from .panda.report import panda_sections
from .table import Column, Table


def _progress(step: str, total_start: float) -> None:
    print(f"[{time.perf_counter() - total_start:6.1f} s] {step}", flush=True)


def _drawings(out: Path) -> list[tuple[str, str]]:
    aic, uaic = aic_graph(1), uaic_graph(1, variant="paper", Kp=2.0, Kd=1.0, Ki=0.1)
    ext = uaic_graph(
        1,
        variant="paper",
        Kp=2.0,
        Kd=1.0,
        Ki=0.1,
        feedforward=(lambda *a: 0.0, 1.0),
        control_cost=1.0,
        smoothing=1.0,
        name="u-AIC with its three extension priors",
    )
    fgai.draw_side_by_side([uaic, aic], out / "factor_graphs_paper.png", titles=["u-AIC", "AIC"])
    ext.draw(out / "factor_graph_uaic_extensions.png")
    made = [
        (
            "The paper's factor-graph figure: u-AIC (left) and AIC (right), one joint",
            "factor_graphs_paper.png",
        ),
        (
            "The u-AIC with the feed-forward, control-cost and smoothing priors",
            "factor_graph_uaic_extensions.png",
        ),
    ]
    draw_blocks(AIC(1), out / "blocks_aic.png")
    draw_blocks(UAIC(1), out / "blocks_uaic.png")
    made += [
        ("Control diagram of the AIC (derived from its graph)", "blocks_aic.png"),
        ("Control diagram of the u-AIC (derived from its graph)", "blocks_uaic.png"),
    ]
    return made


def _gtsam_checks(ticks: tuple[int, ...] = (500, 2500, 4000)) -> list[tuple[str, int, float, float]]:
    """gtsam_check on each model's graph at a few ticks of the figure's closed-loop run."""
    found = []
    for name, ctrl in (
        ("AIC", AIC(preset="paper-2dof")),
        ("u-AIC (MATLAB variant)", UAIC(preset="paper-2dof")),
        (
            "u-AIC (paper, three extension priors)",
            UAIC(
                2,
                Kp=250.0,
                Kd=100.0,
                Ki=0.05,
                feedforward=(lambda *a: np.zeros(2), 10.0),
                control_cost=100.0,
                smoothing=10.0,
            ),
        ),
    ):

        def grab(
            i: int, t: float, q: np.ndarray, dq: np.ndarray, u: np.ndarray, controller: Any, name: str = name
        ) -> None:
            if i in ticks:
                data = controller.tick_data()
                check = fgai.gtsam_check(controller.graph, data)
                found.append((name, i, check.max_mode_difference, check.max_covariance_difference))

        simulate(
            ctrl, goal=GOAL, T=max(ticks) * 1e-3 + 0.002, collision=COLLISION, record=False, callback=grab
        )
    return found


def _header(quick: bool) -> list[str]:
    return [
        "# factorgraph-ai: reproduction report",
        "",
        "Everything below was computed by `fgai reproduce"
        + (" --quick" if quick else "")
        + "` in this run; nothing is pasted.",
        "",
    ]


def _collision_section(out: Path) -> list[str]:
    runs = run_figure_case()
    draw_collision_figure(runs, out / "collision.png")
    b4 = belief_at(runs["AIC"], 4.0)
    return [
        "## The collision figure",
        "",
        "![collision figure](collision.png)",
        "",
        f"AIC belief mu_1 at t = 4 s: **{b4:.4f} rad** (paper: {PAPER_BELIEF_AT_4S}); "
        f"u-AIC belief {belief_at(runs['u-AIC'], 4.0):.4f} rad against the true "
        f"q_1 = {runs['u-AIC'].q[4000, 0]:.4f} rad.",
        "",
    ]


PAPER_TRIALS = 100  # trials per row of the paper's Table I


def _claim_lines(table: dict) -> list[str]:
    """The claims as holds / FAILS; with fewer trials than the paper's, measured but not judged."""
    if table["trials"] < PAPER_TRIALS:
        return [
            f"- measured (not judged, {table['trials']} trials): {text}: {value:.3g}"
            for text, value, _ in claims(table)
        ]
    return [f"- {'holds' if ok else 'FAILS'}: {text}: {value:.3g}" for text, value, ok in claims(table)]


def _comparability_note(table: dict) -> list[str]:
    if table["trials"] >= PAPER_TRIALS:
        return []
    return [
        f"**Not comparable to the paper**: {table['trials']} trials per row, not {PAPER_TRIALS}; the "
        "differences are shown for orientation only, and the claims are measured but not judged. "
        "Run `fgai reproduce` without `--quick` for the comparison.",
        "",
    ]


def _table1_section(out: Path, trials: int, progress: bool = True) -> list[str]:
    """Table I with its claims; the table also goes to table1.json and table1.csv, and to the console."""
    table = run_table1(trials, progress=progress)
    write_json(out / "table1.json", stamp(table, seed=0))
    write_csv(table, out / "table1.csv")
    lines = table1_table(table).markdown().splitlines()
    section = [
        f"## Table I ({table['trials']} trials per row, u-AIC variant {table['variant']}, "
        f"{table['seconds']:.1f} s)",
        "",
        *_comparability_note(table),
        *lines,
        "",
        "Files: [table1.csv](table1.csv), [table1.json](table1.json).",
        "",
        "The paper's claims, measured:",
        "",
    ]
    section += _claim_lines(table) + [""]
    print(format_table(table))
    return section + _settling_bands_lines(table, run_table1(trials, settling_band="peak"))


def _settling_bands_lines(step: dict, peak: dict) -> list[str]:
    """Table I's t_s under both settling bands, and which band the paper's numbers follow."""
    rows = list(step["rows"])
    columns = [
        Column("row"),
        Column("step", "t_s, step band (default)", "s"),
        Column("settled_step", "settled, step band"),
        Column("peak", "t_s, peak band", "s"),
        Column("settled_peak", "settled, peak band"),
        Column("paper", "t_s paper", "s"),
    ]
    table = Table(
        columns,
        [
            {
                "row": r,
                "step": step["rows"][r]["t_s"],
                "settled_step": f"{step['settled'][r]} / {step['trials']}",
                "peak": peak["rows"][r]["t_s"],
                "settled_peak": f"{peak['settled'][r]} / {peak['trials']}",
                "paper": step["paper"][r]["t_s"],
            }
            for r in rows
        ],
    )
    worst = {
        band: max(abs(result["rows"][r]["t_s"] / step["paper"][r]["t_s"] - 1) for r in rows)
        for band, result in (("step", step), ("peak", peak))
    }
    follows = min(worst, key=worst.get)
    other = "peak" if follows == "step" else "step"
    return [
        "Settling time under both bands: 0.5 % of the step size (`step`, the reference settings) and 0.5 % "
        "of the peak error (`peak`, older MATLAB stepinfo); a trial that never settles counts as T - t_c "
        "(in the authors' script its NaN would make the mean NaN):",
        "",
        *table.markdown().splitlines(),
        "",
        f"The paper's t_s follow the **{follows}** band: its largest difference from the paper is "
        f"{100 * worst[follows]:.2f} % (the {other} band's {100 * worst[other]:.2f} %).",
        "",
    ]


def _drawings_section(out: Path) -> list[str]:
    section = ["## The models as factor graphs", ""]
    for caption, name in _drawings(out):
        section += [f"{caption}:", "", f"![{caption}]({name})", ""]
    return section


def _gtsam_section(out: Path) -> list[str]:
    """The GTSAM cross-check as a markdown table; the numbers also go to gtsam_check.json."""
    checks = _gtsam_checks()
    section = [
        "## GTSAM cross-check",
        "",
        "Each model's graph, with the inputs of a tick of the collision run, "
        "solved by GTSAM beside our exact mode:",
        "",
        "| model | tick | max abs mode difference | max abs covariance difference |",
        "| --- | --- | --- | --- |",
    ]
    section += [f"| {m} | {i} | {dm:.2e} | {dc:.2e} |" for m, i, dm, dc in checks] + [""]
    rows = [dict(model=m, tick=i, mode=dm, covariance=dc) for m, i, dm, dc in checks]
    write_json(out / "gtsam_check.json", stamp({"checks": rows}, seed=0))
    return section


def _provenance_section() -> list[str]:
    """Where the report came from, as the JSON files record it under "provenance"."""
    record = provenance(seed=0)
    return ["## Provenance", "", *(f"- {key}: `{value}`" for key, value in record.items()), ""]


def reproduce(out: Path, quick: bool = False, progress: bool = True, force: bool = False) -> Path:
    """Compute every result into ``out`` and write ``out/report.md`` last; returns its path.
    ``quick`` runs 10 Table I trials per row instead of 100 (and the Panda's quick settings).
    The files are built in a staging folder and replace ``out`` as a whole at the end (the
    folder guard: ``force`` writes beside a foreign folder's files, which are kept)."""
    out = Path(out)
    with staged_folder(out, "reproduce", force=force) as staging:
        _build(staging, quick, progress)
    report = out / "report.md"
    if progress:
        print(f"wrote {report}", flush=True)
    return report


def _build(out: Path, quick: bool, progress: bool) -> None:
    start = time.perf_counter()
    sections = _header(quick)
    _progress("collision figure (AIC and u-AIC, 10 s at 1 kHz)", start)
    sections += _collision_section(out)
    trials = 10 if quick else 100
    _progress(f"Table I ({trials} trials per row, 20 s each)", start)
    sections += _table1_section(out, trials, progress)
    _progress("factor-graph drawings", start)
    sections += _drawings_section(out)
    _progress("GTSAM cross-check at ticks of the closed-loop run", start)
    sections += _gtsam_section(out)
    _progress("sensor faults on the 2-DOF arm", start)
    sections += faults_section(out, quick=quick)
    _progress("Panda experiments", start)
    sections += panda_sections(out, quick=quick)
    sections += [f"Total time: {time.perf_counter() - start:.1f} s.", ""] + _provenance_section()
    write_text(out / "report.md", "\n".join(sections))
