"""A run's sensor noise drawn ahead on a helper thread (sims/_noise_ahead.py, issue 23) is the
array one call of the generator draws, and leaves the generator where that call leaves it,
whichever thread draws which chunk; a Panda run that draws ahead records what the Python loop
records, bit for bit."""

import os
import threading

import numpy as np
import pytest

from factorgraph_ai.sims import _noise_ahead, panda
from factorgraph_ai.sims._noise_ahead import CHUNK, NoiseAhead

SCALE = np.array([[1e-3, 2e-3, 3e-3], [4e-2, 5e-2, 6e-2]])


def _one_call(seed: int, ticks: int) -> tuple[np.ndarray, np.random.Generator]:
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((ticks, 2, 3))
    noise *= SCALE
    return noise, rng


@pytest.mark.parametrize("ticks", [0, 5, CHUNK, 2 * CHUNK + 1, 5000])
@pytest.mark.parametrize("ahead", [True, False])
def test_the_noise_is_one_calls_and_the_generator_ends_where_that_call_leaves_it(ticks, ahead, monkeypatch):
    monkeypatch.setattr(_noise_ahead, "spare_core", lambda: ahead)
    monkeypatch.setattr(_noise_ahead, "AHEAD_FROM", 1)
    expected, after = _one_call(11, ticks)
    rng = np.random.default_rng(11)
    drawn = NoiseAhead(rng, SCALE, ticks)
    assert (drawn._thread is not None) == (ahead and ticks > 0)
    drawn.ready(min(ticks, CHUNK + 3))
    assert np.array_equal(drawn.noise[: CHUNK + 3], expected[: CHUNK + 3])
    drawn.close()
    assert drawn._thread is None
    np.testing.assert_array_equal(drawn.noise, expected)
    assert rng.standard_normal() == after.standard_normal()


def test_the_run_draws_the_chunks_the_helper_has_not_reached(monkeypatch):
    """A helper that never gets to run (a loaded machine): the run's own ready() draws every
    chunk, in order, and close() leaves nothing behind."""
    monkeypatch.setattr(_noise_ahead, "spare_core", lambda: True)
    gate = threading.Event()
    real = NoiseAhead._draw_ahead

    def late_helper(self):
        gate.wait()
        real(self)

    monkeypatch.setattr(NoiseAhead, "_draw_ahead", late_helper)
    expected, _ = _one_call(3, 3 * CHUNK)
    drawn = NoiseAhead(np.random.default_rng(3), SCALE, 3 * CHUNK)
    drawn.ready(3 * CHUNK)
    gate.set()
    drawn.close()
    np.testing.assert_array_equal(drawn.noise, expected)


def test_short_runs_and_busy_machines_draw_in_the_calling_thread(monkeypatch):
    assert NoiseAhead(np.random.default_rng(0), SCALE, _noise_ahead.AHEAD_FROM - 1)._thread is None
    monkeypatch.setattr(_noise_ahead, "spare_core", lambda: False)
    assert NoiseAhead(np.random.default_rng(0), SCALE, 10 * CHUNK)._thread is None
    monkeypatch.setattr(_noise_ahead.os, "getloadavg", lambda: (64.0, 64.0, 64.0))
    assert not _noise_ahead.spare_core()


def test_a_batchs_runs_on_threads_or_in_forks_draw_in_their_own_thread(monkeypatch):
    monkeypatch.setattr(_noise_ahead.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    monkeypatch.setattr(_noise_ahead.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert _noise_ahead.spare_core()  # an idle machine, the main thread
    seen = []
    worker = threading.Thread(target=lambda: seen.append(_noise_ahead.spare_core()))
    worker.start()
    worker.join()
    assert seen == [False]
    read, write = os.pipe()
    child = os.fork()
    if child == 0:  # a forked worker: reports, then leaves without running pytest's exit
        os.write(write, b"1" if _noise_ahead.spare_core() else b"0")
        os._exit(0)
    os.waitpid(child, 0)
    assert os.read(read, 1) == b"0"


@pytest.mark.parametrize("name", ["uaic", "aic"])
def test_a_panda_run_that_draws_ahead_records_what_the_python_loop_records(name, monkeypatch):
    monkeypatch.setattr(_noise_ahead, "spare_core", lambda: True)
    started = []
    real_init = NoiseAhead.__init__

    def watched(self, *args):
        real_init(self, *args)
        started.append(self._thread is not None)

    monkeypatch.setattr(NoiseAhead, "__init__", watched)
    exp = panda.tracking_experiment((1,), T=2.5)  # 2500 ticks: drawn ahead, three chunks
    ahead = panda.run(panda.panda_controller(name), exp, seed=5)
    python = panda.run(panda.panda_controller(name), exp, seed=5, compiled=False)
    assert started == [True, True]
    for key in ("q", "dq", "y_q", "y_dq", "u", "mu", "mu_p", "free_energy", "spe"):
        np.testing.assert_array_equal(ahead[key], python[key], err_msg=key)
    # the readings are the state plus the one call's noise (the seed's stream, as before)
    scale = np.stack([np.broadcast_to(exp.noise_q, 7), np.broadcast_to(exp.noise_dq, 7)])
    expected = np.random.default_rng(5).standard_normal((2500, 2, 7)) * scale
    np.testing.assert_array_equal(ahead["y_q"], ahead["q"] + expected[:, 0])
    np.testing.assert_array_equal(ahead["y_dq"], ahead["dq"] + expected[:, 1])
