"""``fgai reproduce``: every result of the paper that this repository computes, into one
folder with a report. The run writes into a staging folder beside ``--out`` and swaps it into
place at the end (factorgraph_ai.files.staged_folder), so the folder always holds one whole
run: an interrupted run leaves the previous folder as it was, and a second run into the same
folder while one is under way fails at once with one line."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from factorgraph_ai.files import staged_folder, write_text
from factorgraph_ai.provenance import provenance

from .arm2dof.reproduction import collision_section, drawings_section, gtsam_section, table1_section
from .faults.report import faults_section
from .panda.reproduction import panda_sections
from .report import Section, render

TITLE = "factorgraph-ai: reproduction report"


def _progress(step: str, total_start: float) -> None:
    print(f"[{time.perf_counter() - total_start:6.1f} s] {step}", flush=True)


def _intro(quick: bool) -> list[str]:
    return [
        "Everything below was computed by `fgai reproduce"
        + (" --quick" if quick else "")
        + "` in this run; nothing is pasted. Every claim of the paper is reported as measured, in one "
        "vocabulary: **holds**, **FAILS** (with its cause) or **not comparable** (with the reason the "
        "measurement cannot be set beside the paper's); nothing was tuned to make a claim hold.",
    ]


def _provenance_section(seconds: float) -> Section:
    """Where the report came from, as the JSON files record it under "provenance"."""
    record = provenance(seed=0)
    return Section("Provenance").add(
        f"Total time: {seconds:.1f} s.", "\n".join(f"- {key}: `{value}`" for key, value in record.items())
    )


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


def _parts(
    out: Path, quick: bool, progress: bool, say: Callable[[str], None]
) -> list[tuple[str, Callable[[], list[Section]]]]:
    """Each part of the report: its progress line and how it runs (in the report's order);
    ``say`` prints a progress line of a part's own steps (each fault experiment)."""
    trials = 10 if quick else 100
    faults = "sensor faults (2-DOF arm" + ("" if quick else ", the Panda") + ", precision learning)"
    return [
        ("collision figure (AIC and u-AIC, 10 s at 1 kHz)", lambda: [collision_section(out)]),
        (f"Table I ({trials} trials per row, 20 s each)", lambda: [table1_section(out, trials, progress)]),
        ("factor-graph drawings", lambda: [drawings_section(out)]),
        ("GTSAM cross-check at ticks of the closed-loop run", lambda: [gtsam_section(out)]),
        (faults, lambda: faults_section(out, quick=quick, progress=say)),
        ("Panda experiments", lambda: panda_sections(out, quick=quick)),
    ]


def _build(out: Path, quick: bool, progress: bool) -> None:
    start = time.perf_counter()
    sections: list[Section] = []

    def say(step: str) -> None:
        if progress:
            _progress(step, start)

    for step, run in _parts(out, quick, progress, say):
        _progress(step, start)
        sections += run()
    sections.append(_provenance_section(time.perf_counter() - start))
    write_text(out / "report.md", render(TITLE, sections, _intro(quick)))
