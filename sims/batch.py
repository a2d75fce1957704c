"""A batch of independent runs (the unit of sweeps, faults and studies) over the cores.

``map_runs(fn, count, workers, kind)`` returns ``[fn(0), ..., fn(count - 1)]`` in order,
computed one after the other, on ``workers`` threads, or in ``workers`` forked processes:

- ``"threads"``: a run spends its physics and (for the u-AIC and the AIC without a
  disturbance script) its control loop inside ``mj_step``, which releases the GIL; the
  Python around a run (building the controller and the simulator, the metrics) holds it, so
  threads pay off for long runs of compiled loops; while they run, the GIL's switch interval
  is short (THREAD_SWITCH_S), so that a run back from ``mj_step`` soon gets the GIL;
- ``"processes"``: ``workers - 1`` forks of this process and this process itself claim the
  runs from a pipe of tokens, a run (or a block of runs) at a time, until it is empty, so a
  worker that gets less of a core (another job on it, longer runs) takes fewer runs and all
  finish together. A fork inherits ``fn`` with everything it refers to, the imported modules
  and the compiled kernels: nothing is pickled but the results, sent back through a pipe;
  every part of a run is parallel and a batch pays one fork per extra core (an empty batch
  of two took 92-121 ms on a ``multiprocessing`` pool under load, 28-54 ms with one fork).
  A result that pickle cannot send fails the batch whichever worker ran it (this process
  checks its own). Only where ``fork`` exists (Linux, macOS); elsewhere the batch runs on
  threads. Ctrl-C stops this process and its forks.

Either way the batch raises the error of its first failing run (by index), as one worker
would: claims are taken in order, and a failure stops the claiming.

A batch holds BLAS at one thread per worker (:func:`factorgraph_ai.threads.small_products`):
the workers fill the cores. Without it two threads raced each other's one-thread blocks and
left OpenBLAS's threaded LAPACK spinning (a potri of 21 x 21 once a run, for the belief's
std): a Panda run on two threads took twice the CPU of one on its own (issue 23).

Every run computes the same numbers wherever it runs (each draws its noise from its own
seed), so the three give identical results; the tests check it.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import multiprocessing
import os
import pickle
import signal
import struct
import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from factorgraph_ai.threads import small_products

__all__ = ["map_runs", "reap_forks", "KINDS"]

KINDS = ("threads", "processes")


def _warm_up() -> None:
    """Compile what a forked worker would otherwise compile once each (MuJoCo's control callback)."""
    from . import _control_callback

    _control_callback.prepare()


#: at most this many claims (4-byte tokens) in a batch's token pipe: written at once (4096
#: bytes, PIPE_BUF: one atomic write that a pipe always holds, whatever its size), before forking
MAX_TOKENS = 1024


def _token_pipe(count: int) -> tuple[int, int]:
    """A pipe holding the batch's claims, the first run of each block of ``size`` runs (one a
    run up to MAX_TOKENS runs), its writing end closed: once it is empty a read gives b"".
    Returns (the reading end, size)."""
    size = -(-count // MAX_TOKENS)
    read, write = os.pipe()
    try:
        os.write(write, struct.pack(f"<{-(-count // size)}I", *range(0, count, size)))
    finally:
        os.close(write)
    return read, size


def _claim_and_run(fn: Callable[[int], Any], tokens: int, size: int, count: int) -> tuple[dict, tuple | None]:
    """Run the blocks this worker claims from the token pipe until it is empty or a run fails:
    ({index: result}, None) or (..., (index, error)); a failure empties the pipe, so that the
    other workers stop after their run in progress. Claims are taken in order, so every run
    before a claimed one is run: the batch can raise the error of its first failing run."""
    done: dict = {}
    while len(raw := os.read(tokens, 4)) == 4:
        first = struct.unpack("<I", raw)[0]
        for i in range(first, min(first + size, count)):
            try:
                done[i] = fn(i)
            except Exception as error:
                while os.read(tokens, 4096):  # the rest of the claims: nobody starts another run
                    pass
                return done, (i, error)
    return done, None


def _unsendable(done: dict) -> tuple | None:
    """(index, error) of the first run whose result pickle cannot send, or None. The caller
    checks its own runs' results too, so that which runs a fork happened to claim never
    decides whether a batch fails."""
    for i in sorted(done):
        try:
            pickle.dumps(done[i], protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as error:
            return i, RuntimeError(
                f"a forked run failed: run {i}'s result cannot be pickled ({error}); "
                "return numbers, arrays, strings, or lists and dicts of them"
            )
    return None


def _sendable(outcome: tuple[dict, tuple | None]) -> bytes:
    """A fork's outcome pickled whole (a pickle that fails half-way writes nothing), or, when
    a result or the error cannot be pickled, the first such failure named."""
    try:
        return pickle.dumps(outcome, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:
        done, failed = outcome
        failures = [f for f in (_unsendable(done),) if f is not None]
        if failed is not None:
            try:
                failures.append((failed[0], pickle.loads(pickle.dumps(failed[1]))))
            except Exception as error:
                failures.append((failed[0], RuntimeError(f"a forked run failed: {failed[1]!r} ({error})")))
        return pickle.dumps(({}, min(failures, key=lambda f: f[0])))


def _run_claims(fn: Callable[[int], Any], tokens: int, size: int, count: int, out: int) -> None:
    """In a fork: its results and failure (see :func:`_claim_and_run`; a Ctrl-C as the failure
    of run -1, raised before any run's error) pickled into ``out``, then exit at once (no
    cleanup of the parent's state: atexit handlers, buffered files, threads)."""
    try:
        outcome: tuple[dict, tuple | None] = _claim_and_run(fn, tokens, size, count)
    except BaseException as error:  # Ctrl-C: the parent raises it (or its own) and waits
        outcome = ({}, (-1, error))
    try:
        with os.fdopen(out, "wb") as pipe:
            pipe.write(_sendable(outcome))
    finally:
        os._exit(0)


def _fork(child: Callable[[int], None]) -> tuple[int, int]:
    """A fork running ``child(write end of its result pipe)``: (its pid, the pipe's reading end)."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        os.close(read)
        child(write)
    os.close(write)
    return pid, read


def _collect(pid: int, read: int) -> tuple[dict, tuple | None]:
    """A fork's results and failure, once it has closed its pipe. It exits next: a thread
    waits for it (see :func:`reap_forks`), as the exit of a fork of a large process (unmapping
    its copy of a few hundred MB) took 3-14 ms during which the batch had nothing to wait for."""
    with os.fdopen(read, "rb") as pipe:
        data = pipe.read()  # before waiting: a large result fills the pipe until read
    if not data:
        os.waitpid(pid, 0)
        raise RuntimeError(f"a forked worker (pid {pid}) exited without its results")
    _reap_later(pid)
    return pickle.loads(data)


_reapers: list[threading.Thread] = []
_reapers_lock = threading.Lock()


def _reap_later(pid: int) -> None:
    reaper = threading.Thread(target=os.waitpid, args=(pid, 0), name=f"reap fork {pid}", daemon=True)
    reaper.start()
    with _reapers_lock:
        _reapers[:] = [r for r in _reapers if r.is_alive()] + [reaper]


def reap_forks() -> None:
    """Return once every fork of the batches so far has exited and been reaped (a batch returns
    as soon as it has the forks' results; their CPU time counts in ``RUSAGE_CHILDREN`` from now)."""
    with _reapers_lock:
        reapers, _reapers[:] = list(_reapers), []
    for reaper in reapers:
        reaper.join()


atexit.register(reap_forks)  # no fork outlives this process unreaped (its CPU counted by `time`)


def _on_processes(fn: Callable[[int], Any], count: int, workers: int) -> list:
    _warm_up()
    tokens, size = _token_pipe(count)
    forks: list[tuple[int, int]] = []
    try:
        child = functools.partial(_run_claims, fn, tokens, size, count)
        forks = [_fork(child) for _ in range(workers - 1)]
        results, failed = _claim_and_run(fn, tokens, size, count)
        failures = [f for f in (failed, _unsendable(results)) if f is not None]
        while forks:
            done, failed = _collect(*forks[0])
            forks.pop(0)
            results.update(done)
            failures += [failed] if failed is not None else []
        if failures:
            raise min(failures, key=lambda f: f[0])[1]
        return [results[i] for i in range(count)]
    finally:
        os.close(tokens)
        for pid, read in forks:  # stopped early (an error, Ctrl-C): stop the forks still running
            _stop(pid, read)


def _stop(pid: int, read: int) -> None:
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)
    with contextlib.suppress(OSError):
        os.waitpid(pid, 0)
    with contextlib.suppress(OSError):
        os.close(read)


#: the GIL's switch interval while a batch runs on threads (Python's default is 5 ms). A run
#: coming back from ``mj_step`` (its physics and compiled ticks, without the GIL) waits for the
#: GIL while the other thread runs its Python (set-up, metrics); the holder is asked to let go
#: only after the interval, so with 5 ms a thread lost up to 5 ms at each of its run's ten
#: returns. Under load, 32 Panda runs of 10 s on 2 threads went 1.19x -> 1.39x against one
#: thread (issue 23, benchmarks/bench_sweep.py). Results do not depend on it.
THREAD_SWITCH_S = 2e-4

_switch = {"batches": 0, "saved": 0.0}
_switch_lock = threading.Lock()


@contextlib.contextmanager
def _short_switches() -> Iterator[None]:
    """Within the block, the GIL's switch interval at most THREAD_SWITCH_S; the setting before
    the first of any concurrent batches comes back when the last one ends."""
    with _switch_lock:
        if _switch["batches"] == 0:
            _switch["saved"] = sys.getswitchinterval()
            sys.setswitchinterval(min(THREAD_SWITCH_S, _switch["saved"]))
        _switch["batches"] += 1
    try:
        yield
    finally:
        with _switch_lock:
            _switch["batches"] -= 1
            if _switch["batches"] == 0:
                sys.setswitchinterval(_switch["saved"])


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
        with _short_switches(), ThreadPoolExecutor(max_workers=workers) as pool:
            return list(pool.map(fn, range(count)))
