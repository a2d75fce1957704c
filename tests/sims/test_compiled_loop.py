"""The closed loop inside MuJoCo's control callback (issue 23) computes what the Python loop
computes: every recorded array of a Panda run, with F and the SPE read every tick, the same
numbers bit for bit (the same kernel on the same inputs), and within 1e-12 of the numpy
twin's run; the errors, MuJoCo's health checks, Ctrl-C and runs on threads stay as they were."""

import json
import os
import signal
import subprocess
import sys
import threading

import mujoco
import numpy as np
import pytest

from factorgraph_ai import DivergenceError
from factorgraph_ai.models import TICK_KERNEL
from factorgraph_ai.sims import batch, panda
from factorgraph_ai.sims.loop import ClosedLoop
from factorgraph_ai.sims.mujoco_health import SimulationError
from factorgraph_ai.sims.panda.model import TRACKING_BASE_POSE

pytestmark = pytest.mark.skipif(TICK_KERNEL is None, reason="the compiled loop needs numba")
FIELDS = ("q", "dq", "y_q", "y_dq", "u", "tau", "clipped", "mu", "mu_p", "free_energy", "spe", "belief_std")


def _watch(monkeypatch) -> list:
    """Record, run by run, whether the loop's ticks ran compiled (True) or in Python (False)."""
    seen = []
    real = ClosedLoop._run_compiled

    def watched(self, *args):
        seen.append(None)
        seen[-1] = ran = real(self, *args)
        return ran

    monkeypatch.setattr(ClosedLoop, "_run_compiled", watched)
    return seen


def _same(a: dict, b: dict) -> None:
    for key in FIELDS:
        np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)


@pytest.mark.parametrize("name", ["uaic", "aic"])
@pytest.mark.parametrize("monitor", [True, False])
def test_the_compiled_loop_records_what_the_python_loop_records(name, monitor, monkeypatch):
    exp = panda.tracking_experiment((1, 4), T=0.4)
    python = panda.run(panda.panda_controller(name), exp, seed=7, monitor=monitor, compiled=False)
    seen = _watch(monkeypatch)
    controller = panda.panda_controller(name)
    compiled = panda.run(controller, exp, seed=7, monitor=monitor)
    assert seen == [True]
    _same(python, compiled)
    assert np.isnan(compiled["free_energy"]).all() != monitor
    # the controller reads on from where the loop left it: one more step as after the Python loop
    twin = panda.panda_controller(name)
    twin.reset(exp.q0, np.zeros(7))
    for k in range(len(python["t"])):
        twin.step(
            python["y_q"][k], python["y_dq"][k], python["reference"][k], python["reference_velocity"][k]
        )
    np.testing.assert_array_equal(controller.mu, twin.mu)
    np.testing.assert_array_equal(controller.u, twin.u)


def test_runs_with_a_disturbance_or_a_controller_with_more_than_its_tick_keep_the_python_loop(monkeypatch):
    seen = _watch(monkeypatch)
    exp = panda.tracking_experiment((1,), T=0.05)
    panda.run(panda.panda_controller("pid"), exp)
    panda.run(panda.panda_controller("uaic-ff"), exp)
    pushed = panda.tracking_experiment((1,), T=0.05)
    pushed.disturbance = lambda sim, t: None
    panda.run(panda.panda_controller("uaic"), pushed)
    assert seen == [False, False, False]


def test_the_numpy_twin_runs_the_same_trajectory_to_1e_12():
    keys = ("q", "u", "mu", "free_energy", "spe")
    code = (
        "import json, numpy as np; from factorgraph_ai.sims import panda; "
        "r = panda.run(panda.panda_controller('uaic'), panda.tracking_experiment((1,), T=0.3), seed=2); "
        f"print(json.dumps({{k: np.asarray(r[k], float).tolist() for k in {keys!r}}}))"
    )
    env = {**os.environ, "FACTORGRAPH_AI_KERNEL": "numpy"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    numpy_run = json.loads(out.stdout)
    compiled = panda.run(panda.panda_controller("uaic"), panda.tracking_experiment((1,), T=0.3), seed=2)
    for key, value in numpy_run.items():
        np.testing.assert_allclose(compiled[key], value, rtol=1e-12, atol=1e-12, err_msg=key)


def test_a_tick_that_is_not_finite_raises_the_controllers_own_error(monkeypatch):
    # a finite goal so large that the command overflows at tick 120 (a NaN goal is refused by
    # Goals before any tick runs): both paths stop with a SimulationError at that tick
    exp = panda.tracking_experiment((1,), T=0.2)
    goal, _ = exp.references(np.arange(200) * 1e-3)
    bad = np.array(goal)
    bad[120, 2] = 1e308
    exp.reference = lambda t: (bad, None)
    with pytest.raises(SimulationError, match="non-finite torque at tick 120"):
        panda.run(panda.panda_controller("uaic"), exp, compiled=False)
    # the same on the compiled path: there the missing goal velocity is zeros too, as the
    # controller's step writes it (it was the goal once, issue 23), and the tick commits inf
    with pytest.raises(SimulationError, match="non-finite torque at tick 120"):
        panda.run(panda.panda_controller("uaic"), exp)
    # a goal velocity as large overflows the beliefs as well: the compiled tick's own check
    # stops the run and the controller's step, given that tick again, raises its own error
    exp.reference = lambda t: (bad, bad)
    with pytest.raises(DivergenceError, match=r"overflowed to NaN or inf \(tick 120\)"):
        panda.run(panda.panda_controller("uaic"), exp, compiled=False)
    with pytest.raises(DivergenceError, match=r"overflowed to NaN or inf \(tick 120\)") as compiled:
        panda.run(panda.panda_controller("uaic"), exp)
    assert any(entry.name == "_run_compiled" for entry in compiled.traceback)
    assert mujoco.get_mjcb_control() is None  # the callback is removed after the run


def test_mujocos_counters_are_read_after_a_compiled_run(monkeypatch):
    def unstable(sim):  # what MuJoCo records when it resets an unstable state
        sim.data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 1

    exp = panda.Experiment(q0=TRACKING_BASE_POSE, reference=TRACKING_BASE_POSE, T=0.6, setup=unstable)
    seen = _watch(monkeypatch)
    with pytest.raises(SimulationError, match="Panda model 'builtin' unstable by t = 0.600 s"):
        panda.run(panda.panda_controller("uaic"), exp)
    assert seen == [True]


def test_ctrl_c_stops_a_compiled_run_and_leaves_no_callback_behind(monkeypatch):
    from factorgraph_ai.sims import _control_callback

    exp = panda.tracking_experiment((1,), T=120.0)  # most of a minute of ticks: the interrupt comes first
    controller = panda.panda_controller("uaic")
    real, timers = _control_callback.run_ticks, []

    def interrupted_soon(*args):  # Ctrl-C 50 ms after the compiled ticks have begun
        timers.append(threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)))
        timers[-1].start()
        return real(*args)

    _control_callback.prepare()  # the callback compiled before the clock starts
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # Python's own Ctrl-C
    try:
        with monkeypatch.context() as patched, pytest.raises(KeyboardInterrupt):
            patched.setattr(_control_callback, "run_ticks", interrupted_soon)
            panda.run(controller, exp, monitor=False)
    finally:
        for timer in timers:
            timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert len(timers) == 1 and 0 < controller._tick.ticks < 120_000  # stopped within the run
    assert mujoco.get_mjcb_control() is None
    short = panda.tracking_experiment((1,), T=0.1)
    _same(
        panda.run(panda.panda_controller("uaic"), short),
        panda.run(panda.panda_controller("uaic"), short, compiled=False),
    )


def test_a_foreign_control_callback_is_left_alone_and_the_python_loop_runs(monkeypatch):
    seen = []
    mujoco.set_mjcb_control(lambda m, d: seen.append(1))
    try:
        ran = _watch(monkeypatch)
        panda.run(panda.panda_controller("uaic"), panda.tracking_experiment((1,), T=0.01))
        assert ran == [False] and len(seen) >= 10  # still installed: MuJoCo called it at every step
    finally:
        mujoco.set_mjcb_control(None)


@pytest.mark.parametrize("kind", batch.KINDS)
def test_runs_on_threads_and_processes_give_the_sequential_numbers(kind):
    def one(i: int) -> dict:
        exp = panda.tracking_experiment((1 + i % 3,), T=0.3)
        return panda.run(panda.panda_controller(("uaic", "aic")[i % 2]), exp, seed=i)

    sequential = batch.map_runs(one, 4)
    for a, b in zip(sequential, batch.map_runs(one, 4, workers=2, kind=kind)):
        _same(a, b)
    assert mujoco.get_mjcb_control() is None


def test_a_batch_names_the_kinds_it_knows():
    with pytest.raises(ValueError, match="kind must be one of"):
        batch.map_runs(lambda i: i, 3, workers=2, kind="fibres")


def test_bench_sweep_gives_panda_rows_for_threads_and_processes():
    from factorgraph_ai.benchmarks import bench_sweep

    figures = bench_sweep._panda_rates(2, 4.1, 2, repeat=1)
    assert set(figures["runs_per_s"]) == {"sequential", "threads", "processes"}
    assert all(rate > 0 for rate in figures["runs_per_s"].values())
    assert figures["identical"] is True
    assert set(figures["cpu_s_per_run"]) == {"sequential", "threads", "processes"}
    assert all(cpu > 0 for cpu in figures["cpu_s_per_run"].values())  # the forked workers' CPU counted too
    assert figures["process_cpu_bound"] > 0


def _fails_at_five(i: int) -> int:
    if i == 5:
        raise ValueError("run 5 failed")
    return i * i


@pytest.mark.skipif(not hasattr(os, "fork"), reason="forked workers need fork")
def test_forked_workers_keep_the_order_and_raise_a_runs_error():
    assert batch.map_runs(lambda i: i * i, 7, workers=3, kind="processes") == [i * i for i in range(7)]
    assert batch.map_runs(lambda i: -i, 2, workers=5, kind="processes") == [0, -1]  # more workers than runs
    with pytest.raises(ValueError, match="run 5 failed"):  # in the last fork's block
        batch.map_runs(_fails_at_five, 6, workers=2, kind="processes")
    with pytest.raises(RuntimeError, match="a forked run failed"):  # a result pickle cannot send
        batch.map_runs(lambda i: lambda: i, 4, workers=2, kind="processes")
    assert mujoco.get_mjcb_control() is None
