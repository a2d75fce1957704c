"""A batch of runs (sims/batch.py) on threads and forked processes: the sequential results and
errors whatever the workers, runs claimed as workers free up, BLAS at one thread inside, and
Ctrl-C stopping the forks. The Panda runs' own equality is in test_compiled_loop.py."""

import os
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from threadpoolctl import threadpool_info

from factorgraph_ai.sims import batch

forks = pytest.mark.skipif(not hasattr(os, "fork"), reason="forked workers need fork")


def _blas_threads() -> int:
    return max((lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"), default=1)


def _wait_for(path: Path, what: str, seconds: float = 60.0) -> None:
    """Block until ``path`` exists (another worker's run writes it); a test error if it never does."""
    _wait_until(path.exists, f"{what}: {path} never appeared", seconds)


def _wait_until(ready, failure: str, seconds: float = 60.0) -> None:
    stop = time.monotonic() + seconds
    while not ready():
        if time.monotonic() > stop:
            raise TimeoutError(failure)
        time.sleep(0.005)


def _outcome(fn, count: int, workers: int, kind: str):
    try:
        return "ok", batch.map_runs(fn, count, workers, kind)
    except ValueError as error:
        return "error", str(error)


@pytest.mark.parametrize("kind", batch.KINDS)
def test_the_runs_see_one_blas_thread_and_the_setting_comes_back(kind):
    before = _blas_threads()
    assert batch.map_runs(lambda i: _blas_threads(), 4, workers=2, kind=kind) == [1, 1, 1, 1]
    assert batch.map_runs(lambda i: _blas_threads(), 2) == [1, 1]  # one worker too: the same runs
    assert _blas_threads() == before


def test_a_threaded_batch_runs_with_a_short_gil_switch_interval_and_restores_it():
    import sys
    import threading

    before = sys.getswitchinterval()
    inner = threading.Barrier(2)

    def nested(i: int) -> list[float]:  # two batches at once: the setting stays until both end
        inner.wait(timeout=60)
        return batch.map_runs(lambda j: sys.getswitchinterval(), 2, workers=2) + [sys.getswitchinterval()]

    seen = batch.map_runs(nested, 2, workers=2)
    assert np.allclose(seen, batch.THREAD_SWITCH_S, rtol=1e-6, atol=0)  # kept in microseconds
    assert sys.getswitchinterval() == before
    assert batch.map_runs(lambda i: sys.getswitchinterval(), 2) == [before] * 2  # one worker: untouched


@forks
def test_a_forked_batch_returns_before_its_forks_exit_and_every_fork_is_reaped():
    import threading

    def one(i: int) -> tuple[int, int]:
        time.sleep(0.2)  # long enough that every worker claims a run
        return i, os.getpid()

    results = batch.map_runs(one, 6, workers=3, kind="processes")
    assert [r[0] for r in results] == list(range(6))
    forked = {pid for _, pid in results} - {os.getpid()}
    assert forked
    batch.reap_forks()
    assert not [t for t in threading.enumerate() if t.name.startswith("reap fork")]
    for pid in forked:  # reaped: no such child of ours any more
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)


@forks
def test_a_forked_batch_gives_its_runs_to_the_worker_that_is_free(tmp_path):
    """Run 0 waits until run 7 is done: the other worker takes every other run (with blocks
    fixed in advance, the worker of run 0 would hold runs 1-3 back until then)."""
    last_done = tmp_path / "run7"

    def one(i: int) -> int:
        if i == 0:
            _wait_for(last_done, "run 0")
        if i == 7:
            last_done.touch()
        return os.getpid()

    pids = batch.map_runs(one, 8, workers=2, kind="processes")
    assert len(set(pids[1:])) == 1 and pids[0] not in pids[1:]


@pytest.mark.parametrize("kind", batch.KINDS)
def test_a_batch_raises_its_first_failing_runs_error_even_when_a_later_one_fails_first(tmp_path, kind):
    failed_later = tmp_path / "run5"

    def one(i: int) -> int:
        if i == 2:  # the first failing run, which fails after run 5 has
            _wait_for(failed_later, "run 2")
            raise ValueError("run 2 failed")
        if i == 5:
            failed_later.touch()
            raise ValueError("run 5 failed")
        return i

    with pytest.raises(ValueError, match="run 2 failed"):
        batch.map_runs(one, 6, workers=2, kind=kind)


@forks
@settings(max_examples=20, deadline=None)
@given(
    count=st.integers(1, 40),
    workers=st.integers(1, 4),
    failing=st.frozensets(st.integers(0, 39), max_size=3),
)
def test_forked_batches_give_what_one_worker_gives(count, workers, failing):
    def one(i: int) -> int:
        if i in failing:
            raise ValueError(f"run {i} failed")
        return 3 * i + 1

    assert _outcome(one, count, workers, "processes") == _outcome(one, count, 1, "threads")


@forks
def test_ctrl_c_in_the_caller_stops_the_forks(tmp_path):
    caller = os.getpid()

    def one(i: int) -> int:
        if os.getpid() == caller:  # the caller's first run: Ctrl-C once a fork is running
            _wait_until(lambda: any(tmp_path.glob("pid-*")), "no fork's run began")
            raise KeyboardInterrupt
        (tmp_path / f"pid-{os.getpid()}").touch()
        time.sleep(120)  # far longer than the test: only the batch's stop ends it
        return i

    with pytest.raises(KeyboardInterrupt):
        batch.map_runs(one, 4, workers=2, kind="processes")
    (child,) = (int(p.name.split("-")[1]) for p in tmp_path.glob("pid-*"))
    with pytest.raises(ProcessLookupError):  # killed and reaped, not left running
        os.kill(child, 0)
