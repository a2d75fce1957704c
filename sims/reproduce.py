"""``fgai reproduce``: every result of the paper that this repository computes, into one
folder with a report. The run writes into a staging folder beside ``--out`` and swaps it into
place at the end (factorgraph_ai.files.staged_folder), so the folder always holds one whole
run: an interrupted run leaves the previous folder as it was, and a second run into the same
folder while one is under way fails at once with one line."""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from factorgraph_ai.files import staged_folder, write_text
from factorgraph_ai.provenance import provenance

from .arm2dof.reproduction import collision_section, drawings_section, gtsam_section, table1_section
from .faults.report import faults_learning_section, faults_plant_sections, faults_section
from .panda.reproduction import panda_sections
from .report import Section, flatten, render

TITLE = "factorgraph-ai: reproduction report"


def _progress(step: str, total_start: float) -> None:
    print(f"[{time.perf_counter() - total_start:6.1f} s] {step}", flush=True)


@dataclass(frozen=True)
class PartTime:
    """How long one part of the report took: wall clock and the CPU time of its process."""

    label: str
    wall: float
    cpu: float


def _intro(quick: bool) -> list[str]:
    return [
        "Everything below was computed by `fgai reproduce"
        + (" --quick" if quick else "")
        + "` in this run; nothing is pasted. Every claim of the paper is reported as measured, in one "
        "vocabulary: **holds**, **FAILS** (with its cause) or **not comparable** (with the reason the "
        "measurement cannot be set beside the paper's); nothing was tuned to make a claim hold.",
    ]


def _provenance_section(seconds: float, times: list[PartTime], workers: int) -> Section:
    """Where the report came from, as the JSON files record it under "provenance", and how
    long each part took."""
    record = provenance(seed=0)
    return Section("Provenance").add(
        f"Total time: {seconds:.1f} s on {workers} worker process{'es' if workers > 1 else ''}. "
        "Each part (wall clock / CPU time of its process):",
        "\n".join(f"- {t.label}: {t.wall:.1f} s / {t.cpu:.1f} s" for t in times),
        "\n".join(f"- {key}: `{value}`" for key, value in record.items()),
    )


def default_workers() -> int:
    """Worker processes for the report's parts: one per core, at most 2 (the parts' longest
    two take most of the time, so more workers buy little)."""
    return max(1, min(2, os.cpu_count() or 1))


def reproduce(
    out: Path, quick: bool = False, progress: bool = True, force: bool = False, workers: int | None = None
) -> Path:
    """Compute every result into ``out`` and write ``out/report.md`` last; returns its path.
    ``quick`` runs 10 Table I trials per row instead of 100 (and the Panda's quick settings).
    The parts run in ``workers`` processes (default :func:`default_workers`; 1: in this
    process, one after the other); the report is the same either way.
    The files are built in a staging folder and replace ``out`` as a whole at the end (the
    folder guard: ``force`` writes beside a foreign folder's files, which are kept)."""
    out = Path(out)
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise ValueError(f"reproduce: workers must be at least 1, got {workers}")
    with staged_folder(out, "reproduce", force=force) as staging:
        _build(staging, quick, progress, workers)
    report = out / "report.md"
    if progress:
        print(f"wrote {report}", flush=True)
    return report


def _parts(
    out: Path, quick: bool, progress: bool, start: float
) -> list[tuple[str, Callable[[], list[Section]]]]:
    """Each part of the report: its progress label and how it runs (in the report's order)."""
    trials = 10 if quick else 100

    def say(step: str) -> None:  # a progress line of a part's own steps (each fault experiment)
        if progress:
            _progress(step, start)

    return [
        ("collision figure (AIC and u-AIC, 10 s at 1 kHz)", lambda: [collision_section(out)]),
        (
            f"Table I ({trials} trials per row, 20 s each; step and peak bands from one run)",
            lambda: [table1_section(out, trials, progress)],
        ),
        ("factor-graph drawings", lambda: [drawings_section(out)]),
        ("GTSAM cross-check at ticks of the closed-loop run", lambda: [gtsam_section(out)]),
        (
            "sensor faults on the 2-DOF arm (reference and step goals)",
            lambda: faults_section(out, quick=quick, progress=say, panda=False, learning=False),
        ),
        (
            "sensor faults on the Panda (reference and step goals)"
            + (": not run in --quick" if quick else ""),
            lambda: [] if quick else faults_plant_sections("panda", out, quick, say),
        ),
        (
            "sensor faults: precision learning with the paper presets"
            + (": not run in --quick" if quick else ""),
            lambda: [faults_learning_section(out, quick, say)],
        ),
        ("Panda experiments", lambda: panda_sections(out, quick=quick)),
    ]


#: The parts started first on the workers, the longest first (measured: the Panda's
#: experiments, then its fault runs, then precision learning and Table I), so that the short
#: ones fill in beside them.
_LONGEST_FIRST = (7, 5, 6, 1)


def _run_part(
    index: int, out: Path, quick: bool, progress: bool, start: float
) -> tuple[list[Section], PartTime]:
    """Run part ``index`` (in a worker process or this one): its flattened sections and its time."""
    label, run = _parts(out, quick, progress, start)[index]
    _progress(f"start: {label}", start)  # always (--no-progress drops the bars, not the parts' lines)
    wall, cpu = time.perf_counter(), time.process_time()
    sections = [flatten(section) for section in run()]
    took = PartTime(label, time.perf_counter() - wall, time.process_time() - cpu)
    _progress(f"done:  {label} ({took.wall:.1f} s, CPU {took.cpu:.1f} s)", start)
    return sections, took


def _order(n: int) -> list[int]:
    return [*(i for i in _LONGEST_FIRST if i < n), *(i for i in range(n) if i not in _LONGEST_FIRST)]


def _run_parts(out: Path, quick: bool, progress: bool, workers: int, start: float) -> list:
    """Every part's (sections, time), in the report's order."""
    n = len(_parts(out, quick, progress, start))
    if workers == 1:
        return [_run_part(i, out, quick, progress, start) for i in range(n)]
    # spawn, not fork: a fork copies locks other threads hold (BLAS, numba, tqdm's monitor), and a
    # forked worker of this run was seen to wait on one forever; a spawned worker imports afresh
    # (a few seconds) and rebuilds its part from the arguments (_run_part)
    context = multiprocessing.get_context("spawn")
    before = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(max_workers=min(workers, n), mp_context=context)
    try:
        futures = {i: pool.submit(_run_part, i, out, quick, progress, start) for i in _order(n)}
        results = [futures[i].result() for i in range(n)]
    except BaseException:  # a part failed or Ctrl-C: stop the other parts now, not at their end
        pool.shutdown(wait=False, cancel_futures=True)
        workers_left = set(multiprocessing.active_children()) - before
        for child in workers_left:
            child.terminate()
        for child in workers_left:  # gone before the staging folder is removed
            child.join(timeout=10)
        raise
    pool.shutdown()
    return results


def _build(out: Path, quick: bool, progress: bool, workers: int) -> None:
    start = time.perf_counter()
    results = _run_parts(out, quick, progress, workers, start)
    sections = [section for part, _ in results for section in part]
    times = [took for _, took in results]
    sections.append(_provenance_section(time.perf_counter() - start, times, workers))
    write_text(out / "report.md", render(TITLE, sections, _intro(quick)))
