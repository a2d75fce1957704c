"""The 2-DOF MuJoCo arm through the loop's compiled path (issue 23): a run of the u-AIC (the
MATLAB variant, whose x_hat the callback carries) or the AIC with one trial records what the
hooks' Python ticks record, bit for bit, with the one-tick actuation delay, the accumulators
and the plant's final state; the numpy twin agrees to 1e-12; what the path cannot run keeps
the Python ticks."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from factorgraph_ai.models import TICK_KERNEL, make_controller
from factorgraph_ai.sims.arm2dof import simulate
from factorgraph_ai.sims.arm2dof.plant import SensorNoise
from factorgraph_ai.sims.loop import ClosedLoop
from factorgraph_ai.sims.metrics import MetricAccumulator

FIELDS = ("q", "dq", "u", "mu", "mu_p", "free_energy", "spe", "q_final", "dq_final")
compiled_only = pytest.mark.skipif(TICK_KERNEL is None, reason="the compiled loop needs numba")


def _watch(monkeypatch) -> list:
    seen: list = []
    real = ClosedLoop._run_compiled

    def watched(self, *args):
        seen.append(real(self, *args))
        return seen[-1]

    monkeypatch.setattr(ClosedLoop, "_run_compiled", watched)
    return seen


def _run(name, compiled, **options):
    return simulate(make_controller(name, "arm2dof"), "mujoco", T=0.6, compiled=compiled, **options)


@compiled_only
@pytest.mark.parametrize("name", ["uaic", "aic"])
@pytest.mark.parametrize("noise_std", [1e-3, 0.0])
def test_the_arm_ticks_inside_mujoco_and_records_what_the_python_ticks_record(name, noise_std, monkeypatch):
    goal = (-0.2, 0.3)
    acc_python, acc_compiled = MetricAccumulator(goal, None, T=0.6), MetricAccumulator(goal, None, T=0.6)
    python = _run(name, False, goal=goal, noise_std=noise_std, seed=3, accumulators=acc_python)
    seen = _watch(monkeypatch)
    compiled = _run(name, True, goal=goal, noise_std=noise_std, seed=3, accumulators=acc_compiled)
    assert seen == [True]
    for key in FIELDS:
        np.testing.assert_array_equal(getattr(compiled, key), getattr(python, key), err_msg=key)
    assert np.all(np.isfinite(compiled.free_energy)) and np.all(np.isfinite(compiled.u))
    assert json.dumps(acc_compiled.result(), default=float) == json.dumps(acc_python.result(), default=float)


@compiled_only
def test_a_collision_a_callback_or_a_batch_keeps_the_python_ticks(monkeypatch):
    seen = _watch(monkeypatch)
    _run("aic", True, goal=(-0.2, 0.3), collision=(0.1, 0.1))
    _run("aic", True, goal=(-0.2, 0.3), callback=lambda *a: None)
    _run("aic", True, goal=[[-0.2, 0.3], [0.1, 0.2]])
    assert seen == [False, False, False]


@compiled_only
def test_the_numpy_twin_runs_the_arm_to_1e_12():
    code = (
        "import json, numpy as np; from factorgraph_ai.models import make_controller; "
        "from factorgraph_ai.sims.arm2dof import simulate; "
        "r = simulate(make_controller('uaic', 'arm2dof'), 'mujoco', T=0.4, seed=5); "
        "print(json.dumps({k: np.asarray(getattr(r, k), float).tolist() for k in ('q', 'u', 'mu')}))"
    )
    env = {**os.environ, "FACTORGRAPH_AI_KERNEL": "numpy"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    compiled = simulate(make_controller("uaic", "arm2dof"), "mujoco", T=0.4, seed=5)
    for key, value in json.loads(out.stdout).items():
        np.testing.assert_allclose(getattr(compiled, key), value, rtol=1e-12, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("ticks", [0, 1, 5, 1024, 2500])
def test_sensor_noise_taken_at_once_is_what_draw_gives_tick_by_tick(ticks):
    one, other = SensorNoise(2, seed=4, chunk=1024), SensorNoise(2, seed=4, chunk=1024)
    other.draw()  # both part-way into a chunk
    one.draw()
    block = one.take(ticks)
    assert block.shape == (ticks, 2, 4)
    for k in range(ticks):
        np.testing.assert_array_equal(block[k], other.draw())
    np.testing.assert_array_equal(one.draw(), other.draw())  # the same state after


@pytest.mark.parametrize("velocity", [None, (0.5, -0.25)])
@pytest.mark.parametrize("ticks", [0, 1, 7])
def test_a_constant_goals_whole_rows_are_its_rows(velocity, ticks):
    from factorgraph_ai.sims.loop import Goals

    goals = Goals.constant(np.array([-0.2, 0.3]), velocity)
    t = np.arange(ticks) * 1e-3
    goal, goal_v = goals.whole(t)
    rows, v_rows = goals.rows(t)
    assert goal.shape == (ticks, 2) and goal.flags.c_contiguous
    np.testing.assert_array_equal(goal, np.asarray(rows, dtype=float).reshape(ticks, 2))
    if velocity is None:
        assert goal_v is None
    else:
        np.testing.assert_array_equal(goal_v, np.asarray(v_rows, dtype=float).reshape(ticks, 2))


def test_the_arms_models_are_copies_of_one_compiled_model():
    from factorgraph_ai.sims.arm2dof.mujoco_plant import MujocoArm2Dof

    one, other = MujocoArm2Dof(1), MujocoArm2Dof(1)
    assert one.model is not other.model
    one.model.opt.timestep = 0.5  # a change to one plant's model stays there
    assert other.model.opt.timestep == 1e-3 and MujocoArm2Dof(1).model.opt.timestep == 1e-3


@compiled_only
@pytest.mark.parametrize("name", ["uaic", "aic"])
def test_a_run_that_overflows_raises_the_python_ticks_error(name, tmp_path, monkeypatch):
    from factorgraph_ai.sims.mujoco_health import SimulationError

    monkeypatch.chdir(tmp_path)  # MuJoCo logs the non-finite control it was given to MUJOCO_LOG.TXT here

    errors = []
    for compiled in (False, True):  # a goal so large that the commands overflow from tick 0
        with pytest.raises((SimulationError, ArithmeticError, ValueError)) as caught:
            _run(name, compiled, goal=(1e308, 0.3))
        errors.append((type(caught.value), str(caught.value)))
    assert errors[0] == errors[1]
