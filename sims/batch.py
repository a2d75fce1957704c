"""A batch of independent runs (the unit of sweeps, faults and studies) over the cores.

``map_runs(fn, count, workers, kind)`` returns ``[fn(0), ..., fn(count - 1)]`` in order,
computed one after the other, on ``workers`` threads, or in ``workers`` forked processes:

- ``"threads"``: a run spends its physics and (for the u-AIC and the AIC without a
  disturbance script) its control loop inside ``mj_step``, which releases the GIL; the
  Python around a run (building the controller and the simulator, the metrics) holds it, so
  threads pay off for long runs of compiled loops;
- ``"processes"``: ``workers - 1`` forks of this process each run a contiguous block of the
  runs while this process runs the first block itself (a fork inherits ``fn`` with
  everything it refers to, the imported modules and the compiled kernels: nothing is pickled
  but the results, sent back through a pipe), so every part of a run is parallel and a
  batch pays one fork per extra core (an empty batch of two took 92-121 ms on a
  ``multiprocessing`` pool under load, 28-54 ms with one fork). Only where ``fork`` exists
  (Linux, macOS); elsewhere the batch runs on threads. An error in a fork is raised here;
  Ctrl-C stops this process and its forks.

Every run computes the same numbers wherever it runs (each draws its noise from its own
seed), so the three give identical results; the tests check it.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import signal
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from factorgraph_ai.threads import small_products

__all__ = ["map_runs", "KINDS"]

KINDS = ("threads", "processes")


def _warm_up() -> None:
    """Compile what a forked worker would otherwise compile once each (MuJoCo's control callback)."""
    from . import _control_callback

    _control_callback.prepare()


def _run_block(fn: Callable[[int], Any], block: range, out: int) -> None:
    """In a fork: the block's results (or the error that stopped it) pickled into ``out``, then
    exit at once (no cleanup of the parent's state: atexit handlers, buffered files, threads)."""
    try:
        payload: tuple = ("ok", [fn(i) for i in block])
    except BaseException as error:  # Ctrl-C too: the parent raises it (or its own) and waits
        payload = ("error", error)
    try:
        with os.fdopen(out, "wb") as pipe:
            try:
                pickle.dump(payload, pipe, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception as error:  # an unpicklable result or error: say what it was
                pickle.dump(("error", RuntimeError(f"a forked run failed: {payload[1]!r} ({error})")), pipe)
    finally:
        os._exit(0)


def _fork(fn: Callable[[int], Any], block: range) -> tuple[int, int]:
    """A fork running ``block`` (see :func:`_run_block`): (its pid, the pipe's reading end)."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        os.close(read)
        _run_block(fn, block, write)
    os.close(write)
    return pid, read


def _collect(pid: int, read: int) -> list:
    """A fork's results (its error raised here), once it has exited."""
    with os.fdopen(read, "rb") as pipe:
        data = pipe.read()  # before waiting: a large result fills the pipe until read
    os.waitpid(pid, 0)
    if not data:
        raise RuntimeError(f"a forked worker (pid {pid}) exited without its results")
    status, value = pickle.loads(data)
    if status == "error":
        raise value
    return value


def _on_processes(fn: Callable[[int], Any], count: int, workers: int) -> list:
    _warm_up()
    bounds = [count * w // workers for w in range(workers + 1)]
    blocks = [range(bounds[w], bounds[w + 1]) for w in range(workers)]
    forks: list[tuple[int, int]] = []
    try:
        forks = [_fork(fn, block) for block in blocks[1:]]
        results = [fn(i) for i in blocks[0]]
        while forks:
            pid, read = forks[0]
            results += _collect(pid, read)
            forks.pop(0)
        return results
    finally:
        for pid, read in forks:  # stopped early (an error, Ctrl-C): stop the forks still running
            _stop(pid, read)


def _stop(pid: int, read: int) -> None:
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)
    with contextlib.suppress(OSError):
        os.waitpid(pid, 0)
    with contextlib.suppress(OSError):
        os.close(read)


def map_runs(fn: Callable[[int], Any], count: int, workers: int = 1, kind: str = "threads") -> list:
    """``[fn(0), ..., fn(count - 1)]``, on ``workers`` threads or forked processes (see the module
    docstring); one worker, or one run, runs here."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    workers = min(int(workers), count)
    with small_products():
        if workers <= 1:
            return [fn(i) for i in range(count)]
        if kind == "processes" and "fork" in multiprocessing.get_all_start_methods():
            return _on_processes(fn, count, workers)
        with ThreadPoolExecutor(max_workers=workers) as pool:
            return list(pool.map(fn, range(count)))
