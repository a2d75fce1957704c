"""A run's sensor noise drawn ahead on a helper thread while the run ticks (issue 23).

A MuJoCo run through the loop's fast path adds every tick's noise from one array [N, 2, n]
drawn before the run: numpy's normals, about 0.17 us of a Panda tick's 3-4 us, all of it
before the first step. :class:`NoiseAhead` draws the same array from the same generator, in
the same order, chunk by chunk on a helper thread (numpy's fill releases the GIL, and so does
``mj_step``), so that on a machine with a free core the draws overlap the run's set-up and its
physics; the run waits (:meth:`NoiseAhead.ready`) only for the rows its next chunk of ticks
reads. The numbers are those of one call ``rng.standard_normal((N, 2, n)) * scale``: a
generator's float64 normals are one sequence, however it is split into calls.

Short runs (fewer than :data:`AHEAD_FROM` ticks) draw in the calling thread: starting a thread
would cost more than it hides; so do a batch's runs and runs on a machine without a spare core
(:func:`spare_core`: the helper would only take turns with the run, measured 4.22 against
4.05 us a Panda tick by the wall clock at load 4 on 2 cores). :meth:`NoiseAhead.close` draws
what is left and waits for the helper (a few milliseconds at most), so that the generator's
state after a run is the same whether it stopped early (an error, Ctrl-C) or not.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np

__all__ = ["NoiseAhead", "AHEAD_FROM", "CHUNK", "spare_core", "workers_beside"]

#: rows drawn per call (the compiled loop's chunk of ticks: one wait per mj_step call)
CHUNK = 1024
#: runs of at least this many ticks draw on a helper thread
AHEAD_FROM = 2 * CHUNK


#: set in a forked child: a batch's worker (sims/batch.py) shares the cores with its siblings
_forked = {"child": False}
#: workers of a batch running beside this process's runs (sims/batch.py), one core each: a
#: forked batch's caller runs its share on its main thread, beside the forks
_beside = [0]
_beside_lock = threading.Lock()


def _mark_child() -> None:
    _forked["child"] = True


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_mark_child)


@contextlib.contextmanager
def workers_beside(count: int) -> Iterator[None]:
    """Within the block, ``count`` more workers (a batch's, sims/batch.py) run beside each run,
    each on a core of its own: a helper thread needs a core beyond those (the last minute's
    load average trails a batch that has just begun)."""
    with _beside_lock:
        _beside[0] += count
    try:
        yield
    finally:
        with _beside_lock:
            _beside[0] -= count


def spare_core() -> bool:
    """Whether a helper thread can be expected to run beside this one: a run on the main thread
    of a process that is not a forked worker (the runs of a batch, on threads or in forks, keep
    the cores busy themselves; the load average lags them by a minute), with a core left beside
    a batch's other workers (:func:`workers_beside`) and the last minute's load average (this
    run's own thread counts about one) at least half a core below the cores this process may
    use (2 cores: below 1.5, i.e. nothing else running)."""
    if _forked["child"] or threading.current_thread() is not threading.main_thread():
        return False
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except OSError:
        return False
    beside = _beside[0]
    return cores >= 2 + beside and load + 0.5 + beside < cores


class NoiseAhead:
    """``noise`` [ticks, 2, n]: ``rng``'s standard normals times ``scale`` [2, n] (position and
    velocity rows), drawn chunk by chunk; :meth:`ready` returns once the first rows are drawn.

    Either thread draws the next chunk, one at a time under ``_turn`` (the generator's order is
    the chunks' order): the helper ahead of the run, and the run itself when it needs rows the
    helper has not reached (a loaded machine may not run the helper in time; the run then never
    waits for more than the one chunk being drawn)."""

    def __init__(self, rng: np.random.Generator, scale: np.ndarray, ticks: int) -> None:
        self.scale = np.asarray(scale, dtype=float)
        self.noise = np.empty((int(ticks), *self.scale.shape))
        self._rng, self._drawn = rng, 0
        self._turn = threading.Lock()
        self._thread: threading.Thread | None = None
        if ticks < AHEAD_FROM or not spare_core():
            self.ready(ticks)
        else:
            self._thread = threading.Thread(target=self._draw_ahead, name="noise-ahead", daemon=True)
            self._thread.start()

    def _draw_next(self) -> None:
        """The next chunk (the caller holds ``_turn``)."""
        start = self._drawn
        rows = self.noise[start : start + CHUNK]
        self._rng.standard_normal(out=rows)
        rows *= self.scale
        self._drawn = start + len(rows)

    def _draw_ahead(self) -> None:
        while True:
            with self._turn:
                if self._drawn >= len(self.noise):
                    return
                try:
                    self._draw_next()
                except BaseException:  # the run's thread meets the same error when it draws
                    return

    def ready(self, rows: int) -> None:
        """Return once the noise of the first ``rows`` ticks is drawn (drawing it here if needed)."""
        rows = min(int(rows), len(self.noise))
        while self._drawn < rows:
            with self._turn:
                if self._drawn < rows:
                    self._draw_next()

    def close(self) -> None:
        """Draw what is left and stop the helper: the generator is then in its state after all
        the draws, however the run ended."""
        self.ready(len(self.noise))
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def __enter__(self) -> NoiseAhead:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
