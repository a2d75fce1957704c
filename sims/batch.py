"""A batch of independent runs (the unit of sweeps, faults and studies) over the cores.

``map_runs(fn, count, workers, kind)`` returns ``[fn(0), ..., fn(count - 1)]`` in order,
computed one after the other, on ``workers`` threads, or in ``workers`` forked processes:

- ``"threads"``: a run spends its physics and (for the u-AIC and the AIC without a
  disturbance script) its control loop inside ``mj_step``, which releases the GIL; the
  Python around a run (building the controller and the simulator, the metrics) holds it, so
  threads pay off for long runs of compiled loops;
- ``"processes"``: each worker a fork of this process (it inherits ``fn`` with everything it
  refers to, the imported modules and the compiled kernels: nothing is pickled but the
  results), so every part of a run is parallel. Only where ``fork`` exists (Linux, macOS);
  elsewhere the batch runs on threads.

Every run computes the same numbers wherever it runs (each draws its noise from its own
seed), so the three give identical results; the tests check it.
"""

from __future__ import annotations

import itertools
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

__all__ = ["map_runs", "KINDS"]

KINDS = ("threads", "processes")

#: the batches in progress, for the forked workers to find their function by key
_JOBS: dict[int, Callable[[int], Any]] = {}
_keys = itertools.count()


def _call(job: tuple[int, int]) -> Any:
    key, index = job
    return _JOBS[key](index)


def _warm_up() -> None:
    """Compile what a forked worker would otherwise compile once each (MuJoCo's control callback)."""
    from . import _control_callback

    _control_callback.prepare()


def _on_processes(fn: Callable[[int], Any], count: int, workers: int) -> list:
    _warm_up()
    key = next(_keys)
    _JOBS[key] = fn
    try:
        with multiprocessing.get_context("fork").Pool(workers) as pool:
            chunk = -(-count // workers)  # contiguous blocks: one hand-over per worker
            return pool.map(_call, [(key, i) for i in range(count)], chunksize=chunk)
    finally:
        del _JOBS[key]


def map_runs(fn: Callable[[int], Any], count: int, workers: int = 1, kind: str = "threads") -> list:
    """``[fn(0), ..., fn(count - 1)]``, on ``workers`` threads or forked processes (see the module
    docstring); one worker, or one run, runs here."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    workers = min(int(workers), count)
    if workers <= 1:
        return [fn(i) for i in range(count)]
    if kind == "processes" and "fork" in multiprocessing.get_all_start_methods():
        return _on_processes(fn, count, workers)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(fn, range(count)))
