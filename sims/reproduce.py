"""``fgai reproduce``: every result of the paper that this repository computes, into one
folder with a report. The run writes into a staging folder beside ``--out`` and swaps it into
place at the end (factorgraph_ai.files.staged_folder), so the folder always holds one whole
run: an interrupted run leaves the previous folder as it was, and a second run into the same
folder while one is under way fails at once with one line."""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from threadpoolctl import threadpool_limits

from factorgraph_ai.files import staged_folder, write_text
from factorgraph_ai.provenance import provenance

from .arm2dof.reproduction import collision_section, drawings_section, gtsam_section, table1_section
from .faults.report import INTRO as FAULTS_INTRO
from .faults.report import faults_learning_section, faults_plant_sections
from .panda.reproduction import panda_experiment_sections, panda_study_sections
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
        f"Total time: {seconds:.1f} s on {_processes(workers)}, the longest parts first. "
        "Each part (wall clock / CPU time of its process):",
        "\n".join(f"- {t.label}: {t.wall:.1f} s / {t.cpu:.1f} s" for t in times),
        "\n".join(f"- {key}: `{value}`" for key, value in record.items()),
    )


def _processes(workers: int) -> str:
    if workers == 1:
        return "1 process"
    return f"{workers} processes (this one and {workers - 1} spawned worker{'s' if workers > 2 else ''})"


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


@dataclass(frozen=True)
class Part:
    """One part of the report: its progress label, how it runs, and what it cost when measured
    (CPU seconds, :data:`_COST`), by which the parts are started longest first."""

    key: str
    label: str
    run: Callable[[], list[Section]]
    cost: float


#: CPU seconds of each part, (``--quick``, full), measured with ``fgai reproduce [--quick]``
#: on a quiet machine (load 1 to 1.6; the "Provenance" section lists them): full with each
#: process's BLAS share, quick on the reference goals only. Only their order matters: the
#: longest parts start first and the short ones fill in beside them (so the last part to
#: finish is a short one).
_COST = {
    "collision": (1.3, 1.8),
    "table1": (0.8, 2.5),
    "drawings": (1.0, 0.8),
    "gtsam": (0.3, 0.3),
    "faults-arm": (8.4, 30.3),
    "faults-panda": (12.1, 35.3),
    "faults-learning": (0.0, 11.5),
    # the Panda experiments' part split in two (the experiments, the studies): their quiet total
    # shared as measured apart under load 5.5 (quick 7.1 / 6.0 s, full 14.9 / 13.9 s)
    "panda": (6.2, 12.6),
    "panda-studies": (5.3, 11.8),
}


def report_parts(out: Path, quick: bool, progress: bool, start: float) -> list[Part]:
    """Each part of the report (in the report's order)."""
    trials = 10 if quick else 100

    def say(step: str) -> None:  # a progress line of a part's own steps (each fault experiment)
        if progress:
            _progress(step, start)

    runs: list[tuple[str, str, Callable[[], list[Section]]]] = [
        ("collision", "collision figure (AIC and u-AIC, 10 s at 1 kHz)", lambda: [collision_section(out)]),
        (
            "table1",
            f"Table I ({trials} trials per row, 20 s each; step and peak bands from one run)",
            lambda: [table1_section(out, trials, progress)],
        ),
        ("drawings", "factor-graph drawings", lambda: [drawings_section(out)]),
        ("gtsam", "GTSAM cross-check at ticks of the closed-loop run", lambda: [gtsam_section(out)]),
        (
            "faults-arm",
            "sensor faults on the 2-DOF arm (reference and step goals)"
            + (", quick: reference goals" if quick else ""),
            lambda: _faults_arm(out, quick, say),
        ),
        (
            "faults-panda",
            "sensor faults on the Panda (reference and step goals)"
            + (", quick: reference goals" if quick else ""),
            lambda: faults_plant_sections("panda", out, quick, say),
        ),
        (
            "faults-learning",
            "sensor faults: precision learning with the paper presets"
            + (": not run in --quick" if quick else ""),
            lambda: [faults_learning_section(out, quick, say)],
        ),
        (
            "panda",
            "Panda experiments" + (", quick" if quick else ""),
            lambda: panda_experiment_sections(out, quick=quick),
        ),
        (
            "panda-studies",
            "Panda studies" + (", quick" if quick else ""),
            lambda: panda_study_sections(out, quick=quick),
        ),
    ]
    return [Part(key, label, run, _COST[key][0 if quick else 1]) for key, label, run in runs]


def _faults_arm(out: Path, quick: bool, say: Callable[[str], None]) -> list[Section]:
    """The fault experiments' heading and the 2-DOF arm's runs (the Panda's and precision
    learning are parts of their own, so that the workers share the fault runs)."""
    head = Section("Sensor faults (2-DOF arm, encoders + camera; the Panda)" + (" (quick)" if quick else ""))
    return [head.add(FAULTS_INTRO), *faults_plant_sections("analytic", out, quick, say)]


def _run_part(
    index: int, out: Path, quick: bool, progress: bool, start: float, blas_threads: int | None = None
) -> tuple[list[Section], PartTime]:
    """Run part ``index`` (in a worker process or this one): its flattened sections and its time.
    ``blas_threads``: this process's share of the cores for BLAS (several processes at once)."""
    part = report_parts(out, quick, progress, start)[index]
    _progress(f"start: {part.label}", start)  # always (--no-progress drops the bars, not the parts' lines)
    wall, cpu = time.perf_counter(), time.process_time()
    with threadpool_limits(limits=blas_threads, user_api="blas"):
        sections = [flatten(section) for section in part.run()]
    took = PartTime(part.label, time.perf_counter() - wall, time.process_time() - cpu)
    _progress(f"done:  {part.label} ({took.wall:.1f} s, CPU {took.cpu:.1f} s)", start)
    return sections, took


def longest_first(parts: list[Part]) -> list[int]:
    """The parts' indices in the order they start: the most costly first (ties: report order)."""
    return sorted(range(len(parts)), key=lambda i: -parts[i].cost)


class _Queue:
    """The parts not yet started, taken in order by this process and the feeder thread."""

    def __init__(self, order: list[int]) -> None:
        self._left, self._lock = list(order), threading.Lock()

    def take(self) -> int | None:
        with self._lock:
            return self._left.pop(0) if self._left else None

    def clear(self) -> None:
        with self._lock:
            self._left.clear()


def _feed(
    pool: ProcessPoolExecutor, slots: int, queue: _Queue, args: tuple, results: dict, errors: list
) -> None:
    """The feeder thread: keep ``slots`` parts running in the pool's workers, taking the next part
    from ``queue`` as each one ends; a failed part stops the feeding (this process re-raises its
    error when its own part ends: an interrupt sent from here could land in its clean-up)."""
    running: dict[Future, int] = {}
    try:
        while True:
            while len(running) < slots and (i := queue.take()) is not None:
                running[pool.submit(_run_part, i, *args)] = i
            if not running:
                return
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                results[running.pop(future)] = future.result()
    except BaseException as error:  # noqa: B036 (the main thread re-raises it)
        errors.append(error)
        queue.clear()


def _run_parts(out: Path, quick: bool, progress: bool, workers: int, start: float) -> list:
    """Every part's (sections, time), in the report's order. With ``workers`` > 1 this process
    runs parts itself (its imports are done) beside ``workers - 1`` spawned worker processes,
    each taking the next part, longest first, as it becomes free."""
    parts = report_parts(out, quick, progress, start)
    if workers == 1:
        return [_run_part(i, out, quick, progress, start) for i in range(len(parts))]
    # each process's BLAS on its share of the cores: OpenBLAS's own threads in two processes on
    # two cores wait for each other (the Panda's fault part took 60 s of CPU beside another part,
    # 35 s alone)
    args = (out, quick, progress, start, max(1, (os.cpu_count() or 1) // workers))
    queue = _Queue(longest_first(parts))
    results: dict[int, tuple[list[Section], PartTime]] = {}
    errors: list[BaseException] = []
    # spawn, not fork: a fork copies locks other threads hold (BLAS, numba, tqdm's monitor), and a
    # forked worker of this run was seen to wait on one forever; a spawned worker imports afresh
    # (a few seconds) and rebuilds its part from the arguments (_run_part)
    slots = min(workers - 1, len(parts) - 1)
    before = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(max_workers=slots, mp_context=multiprocessing.get_context("spawn"))
    try:
        i = queue.take()  # this process starts at once: the longest part is its own
        feeder = threading.Thread(target=_feed, args=(pool, slots, queue, args, results, errors), daemon=True)
        feeder.start()
        while i is not None and not errors:
            results[i] = _run_part(i, *args)
            i = queue.take()
        while feeder.is_alive():  # a timed join: Ctrl-C still reaches this thread
            feeder.join(0.2)
        if errors:
            raise errors[0]
    except BaseException as error:  # a part failed or Ctrl-C: stop the other parts now, not at their end
        queue.clear()
        _stop(pool, before)
        raise _cause(error, errors) from None
    pool.shutdown()
    return [results[i] for i in range(len(parts))]


def _cause(error: BaseException, errors: list) -> BaseException:
    """What the run stops with: a worker's failed part, else what stopped this process (Ctrl-C,
    which on a terminal also reaches the workers and breaks their pool, or a part of its own)."""
    if errors and not isinstance(errors[0], (KeyboardInterrupt, BrokenProcessPool)):
        return errors[0]
    return error


def _stop(pool: ProcessPoolExecutor, before: set) -> None:
    """Stop the pool's workers now (their parts' results are not needed), all of them: the
    shutdown waits for a submit under way in the feeder, so its worker is listed after it."""
    pool.shutdown(wait=False, cancel_futures=True)
    workers = set(multiprocessing.active_children()) - before
    for child in workers:
        child.terminate()
    for child in workers:  # gone before the staging folder is removed
        child.join(timeout=10)


def _build(out: Path, quick: bool, progress: bool, workers: int) -> None:
    start = time.perf_counter()
    # the first line as soon as the folder is this run's (always, as the parts' lines)
    _progress(f"reproduce{' --quick' if quick else ''}: the report's parts on {workers} process(es)", start)
    results = _run_parts(out, quick, progress, workers, start)
    sections = [section for part, _ in results for section in part]
    times = [took for _, took in results]
    sections.append(_provenance_section(time.perf_counter() - start, times, workers))
    write_text(out / "report.md", render(TITLE, sections, _intro(quick)))
