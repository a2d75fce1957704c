"""Simulation faults reach the user as one clear error (issue 10): MuJoCo's instability counters,
a NaN torque at its tick, trial files that do not pair, and command-line flags checked before
any run."""

import mujoco
import numpy as np
import pytest

from factorgraph_ai.cli import main
from factorgraph_ai.sims.arm2dof import TrialsFileError
from factorgraph_ai.sims.arm2dof.mujoco_plant import MujocoArm2Dof
from factorgraph_ai.sims.mujoco_health import CHECK_EVERY, SimulationError
from factorgraph_ai.sims.panda import PandaSim


def test_a_nan_torque_is_an_error_at_its_tick():
    sim = PandaSim()
    sim.step(np.zeros(sim.n))
    tau = np.zeros(sim.n)
    tau[3] = np.nan
    with pytest.raises(SimulationError, match=r"t = 0\.001 s.*entry/entries \[3\].*zero torque"):
        sim.step(tau)
    arm = MujocoArm2Dof()
    with pytest.raises(SimulationError, match="2-DOF arm"):
        arm.step([np.inf, 0.0])


def test_mujoco_instability_counters_raise_naming_the_model_and_time():
    sim = PandaSim()
    for _ in range(CHECK_EVERY - 1):
        sim.step(np.zeros(sim.n))
    # what MuJoCo records when it finds huge accelerations (and then silently resets the state)
    sim.data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 1
    with pytest.raises(
        SimulationError, match=r"Panda model 'builtin' unstable by t = 0\.100 s.*accelerations"
    ):
        sim.step(np.zeros(sim.n))


def test_a_truly_unstable_mjcf_is_caught_by_the_counters(tmp_path, monkeypatch):
    # a 1 g link driven by a huge torque: MuJoCo finds the accelerations huge and resets
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to MUJOCO_LOG.TXT in the cwd
    xml = """<mujoco><option timestep="0.001"/><worldbody><body><joint name="j" type="hinge"/>
    <geom size="0.01" mass="0.001"/></body></worldbody>
    <actuator><motor joint="j" gear="1"/></actuator></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.ctrl[:] = 1e30
    mujoco.mj_step(model, data, 5)
    from factorgraph_ai.sims.mujoco_health import check_warnings

    with pytest.raises(SimulationError, match="the 1 g link unstable"):
        check_warnings(data, "the 1 g link", data.time)


def test_trial_files_that_do_not_pair_are_one_line_at_the_command_line(monkeypatch, capsys):
    import factorgraph_ai.sims.arm2dof.trials as trials

    real = trials.load_trials

    def short_collision_file(collision):
        out = real(collision)
        return {k: v[:-1] for k, v in out.items()} if collision else out

    monkeypatch.setattr(trials, "load_trials", short_collision_file)
    with pytest.raises(TrialsFileError, match=r"\(100 rows\) and .*\(99 rows\) do not pair"):
        trials.load_trial_pair()
    assert main(["table1", "--trials", "1", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "do not pair row by row" in err[0]


@pytest.mark.parametrize(
    "argv, words",
    [
        (["table1", "--seed", "-5"], "--seed must be between 0"),
        (["table1", "--json", "out.txt"], "--json out.txt: use a file name ending in .json"),
        (["figure", "collision", "--plot", "fig.jpg"], "--plot fig.jpg"),
        (["panda", "tracking", "--video", "clip.avi"], "unknown video format .avi"),
        (["panda", "compare", "--json", "{file}/x.json"], "cannot be written"),
        (["reproduce", "--out", "{file}"], "this is a file, not a folder"),
        (["panda", "tracking", "--seed", "x"], "--seed takes a whole number"),
    ],
)
def test_bad_flags_fail_in_one_line_before_any_run(argv, words, capsys, tmp_path):
    (tmp_path / "afile").write_text("")
    argv = [a.format(file=tmp_path / "afile") for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own checks
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err


def test_a_panda_run_reads_mujocos_counters_after_its_loop():
    from factorgraph_ai.models import make_controller
    from factorgraph_ai.sims.panda import Experiment, run
    from factorgraph_ai.sims.panda.model import TRACKING_BASE_POSE

    def unstable_at_half_a_second(sim, t):
        if abs(t - 0.5) < 1e-9:  # what MuJoCo records when it resets an unstable state
            sim.data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 1

    exp = Experiment(
        q0=TRACKING_BASE_POSE, reference=TRACKING_BASE_POSE, T=0.6, disturbance=unstable_at_half_a_second
    )
    with pytest.raises(SimulationError, match="Panda model 'builtin' unstable by t = 0.600 s"):
        run(make_controller("pid", "panda"), exp)
