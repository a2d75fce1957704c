"""The MuJoCo Panda: model facts, loading other MJCFs, the simulator's disturbances, the run
protocol, the baselines, the experiments' metrics and the video writer."""

from __future__ import annotations

import json
import types

import mujoco  # noqa: E402  (after the sims import, which picks the GL backend)
import numpy as np
import pytest

from factorgraph_ai.models.baselines import PID, Impedance, ZeroTorque
from factorgraph_ai.sims.panda import (
    JOINT_RANGES,
    TORQUE_LIMITS,
    TRACKING_BASE_POSE,
    Experiment,
    PandaModelError,
    PandaSim,
    load_panda,
    run,
)
from factorgraph_ai.sims.panda import experiments as E
from factorgraph_ai.sims.panda import model as P


@pytest.fixture(scope="module")
def panda():
    return load_panda("builtin")


# --------------------------------------------------------------------------- the model


def test_gravity_compensation_holds_the_base_pose_with_zero_command(panda):
    sim = PandaSim(panda)
    sim.reset(TRACKING_BASE_POSE)
    for _ in range(2000):  # 2 s at 1 kHz
        sim.step(np.zeros(7))
    assert np.max(np.abs(sim.q - TRACKING_BASE_POSE)) < 1e-3
    # and it is the compensation doing it: without gravcomp the arm falls
    sim.reset(TRACKING_BASE_POSE)
    sim.model.body_gravcomp[:] = 0.0
    for _ in range(300):
        sim.step(np.zeros(7))
    assert np.max(np.abs(sim.q - TRACKING_BASE_POSE)) > 1e-2


def test_limits_and_motors_read_back_from_the_model(panda):
    m = panda.model
    assert panda.joint_names == tuple(f"joint{i}" for i in range(1, 8))
    np.testing.assert_allclose(panda.torque_limits, TORQUE_LIMITS)
    np.testing.assert_allclose(panda.joint_ranges, JOINT_RANGES)
    a = panda.actuator_ids
    np.testing.assert_allclose(m.actuator_ctrlrange[a], np.c_[-TORQUE_LIMITS, TORQUE_LIMITS])
    np.testing.assert_allclose(m.actuator_forcerange[a], np.c_[-TORQUE_LIMITS, TORQUE_LIMITS])
    assert np.all(m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE)
    assert np.all(m.actuator_gainprm[a, 0] == 1.0)
    np.testing.assert_allclose(m.jnt_range[panda.joint_ids], JOINT_RANGES)
    assert panda.n_substeps * panda.timestep == pytest.approx(1e-3)
    assert np.all(m.body_gravcomp[panda.body_ids] == 1.0)
    # Franka's DH chain: the flange at q = 0 sits at (a7, 0, d1 + d3 + d5 - d_flange)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site("flange").xpos, [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-9)
    # Gaz et al.'s link masses
    masses = m.body_mass[panda.body_ids]
    np.testing.assert_allclose(masses, [4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522])


def _arm_xml(n_hinges=7, servos=True, timestep=0.002, fingers=False, missing_actuator=None):
    bodies, close = [], []
    for i in range(1, n_hinges + 1):
        axis = "0 0 1" if i % 2 else "0 1 0"
        bodies.append(
            f'<body name="b{i}" pos="0 0 0.1"><joint name="j{i}" type="hinge" axis="{axis}" '
            f'range="-2 2"/><geom type="capsule" fromto="0 0 0 0 0 0.1" size="0.03" mass="1"/>'
        )
        close.append("</body>")
    if fingers:
        bodies.append(
            '<body name="finger" pos="0 0 0.1"><joint name="slide" type="slide" axis="1 0 0" '
            'range="0 0.04"/><geom type="box" size="0.01 0.01 0.01" mass="0.05"/>'
        )
        close.append("</body>")
    acts = []
    for i in range(1, n_hinges + 1):
        if i == missing_actuator:
            continue
        if servos:
            acts.append(f'<position name="servo{i}" joint="j{i}" kp="300" kv="20" ctrlrange="-2 2"/>')
        else:
            acts.append(f'<motor name="m{i}" joint="j{i}" gear="50"/>')
    return (
        f'<mujoco><compiler angle="radian"/><option timestep="{timestep}"/>'
        f"<worldbody>{''.join(bodies)}{''.join(close)}</worldbody>"
        f"<actuator>{''.join(acts)}</actuator></mujoco>"
    )


def test_a_file_with_position_servos_loads_as_torque_motors(tmp_path):
    path = tmp_path / "arm.xml"
    path.write_text(_arm_xml(servos=True, fingers=True, missing_actuator=7))
    pm = load_panda(path)
    assert pm.source == str(path)
    assert pm.joint_names == tuple(f"j{i}" for i in range(1, 8))
    assert set(pm.replaced_actuators) == {f"servo{i}" for i in range(1, 7)}
    assert len(pm.added_actuators) == 1  # j7 had none
    m = pm.model
    a = pm.actuator_ids
    assert np.all(m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE)
    np.testing.assert_allclose(m.actuator_gainprm[a, :3], np.tile([1.0, 0.0, 0.0], (7, 1)))
    np.testing.assert_allclose(m.actuator_biasprm[a], 0.0)
    np.testing.assert_allclose(m.actuator_ctrlrange[a], np.c_[-TORQUE_LIMITS, TORQUE_LIMITS])
    assert pm.timestep == pytest.approx(1e-3)  # 2 ms does not divide the 1 ms control period
    # behaves as torque motors: zero command leaves a displaced (gravity-compensated) arm where it
    # is, where the servos would have pulled it back to 0; a torque command moves it
    sim = PandaSim(pm)
    q0 = np.full(7, 0.3)
    sim.reset(q0)
    for _ in range(500):
        sim.step(np.zeros(7))
    assert np.max(np.abs(sim.q - q0)) < 1e-3
    for _ in range(100):
        sim.step(np.r_[1.0, np.zeros(6)])
    assert sim.q[0] > q0[0] + 0.01


def test_a_file_that_is_not_a_7_joint_arm_gets_a_clear_error(tmp_path):
    path = tmp_path / "three.xml"
    path.write_text(_arm_xml(n_hinges=3))
    with pytest.raises(PandaModelError) as err:
        load_panda(path)
    msg = str(err.value)
    assert str(path) in msg and "found 3 hinge joint(s) (j1, j2, j3)" in msg and "builtin" in msg
    with pytest.raises(PandaModelError, match="no MJCF file"):
        load_panda(tmp_path / "missing.xml")


def test_menagerie_without_a_fetcher_says_what_to_do(monkeypatch):
    monkeypatch.delenv("MUJOCO_MENAGERIE_PATH", raising=False)
    real_find_spec = P.importlib.util.find_spec
    monkeypatch.setattr(
        P.importlib.util,
        "find_spec",
        lambda name, *a: None if name == "robot_descriptions" else real_find_spec(name, *a),
    )
    with pytest.raises(PandaModelError, match="builtin"):
        load_panda("menagerie")


# --------------------------------------------------------------------------- the simulator


def test_clipping_and_time_at_limit(panda):
    sim = PandaSim(panda)
    sim.reset(TRACKING_BASE_POSE)
    cmd = np.array([200.0, -100.0, 10.0, 0.0, 20.0, -12.0, 11.0])
    applied = sim.step(cmd)
    np.testing.assert_allclose(applied, [87.0, -87.0, 10.0, 0.0, 12.0, -12.0, 11.0])
    for _ in range(99):
        sim.step(cmd)
    np.testing.assert_allclose(sim.time_at_limit, [0.1, 0.1, 0, 0, 0.1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(sim.data.actuator_force[panda.actuator_ids], applied)

    class Constant:  # the same accounting through run()
        def reset(self, q0, dq0):
            self.mu, self.mu_p, self.free_energy, self.spe = q0, dq0, np.nan, np.nan

        def step(self, y_q, y_dq, goal, goal_velocity=None):
            return cmd

    traj = run(Constant(), Experiment(q0=TRACKING_BASE_POSE, reference=TRACKING_BASE_POSE, T=0.05))
    np.testing.assert_allclose(traj["time_at_limit_s"], [0.05, 0.05, 0, 0, 0.05, 0, 0], atol=1e-12)
    np.testing.assert_allclose(traj["tau"][0], applied)
    assert traj["clipped"].sum() == 3 * 50


def test_run_protocol_readings_and_velocity_reference(panda):
    seen = []

    class Recorder:
        uses_velocity_reference = False

        def reset(self, q0, dq0):
            self.mu, self.mu_p, self.free_energy, self.spe = q0, dq0, 0.0, 0.0

        def step(self, y_q, y_dq, goal, goal_velocity=None):
            seen.append(goal_velocity)
            self.mu, self.mu_p = y_q.copy(), y_dq.copy()
            return np.zeros(7)

    exp = E.tracking_experiment((1,), T=0.02, noise_q=1e-3, noise_dq=1e-2)
    a, b = run(Recorder(), exp, seed=3), run(Recorder(), exp, seed=3)
    assert all(v is None for v in seen)
    np.testing.assert_array_equal(a["y_q"], b["y_q"])  # seeded
    assert 0 < np.std(a["y_q"] - a["q"]) < 3e-3 and 0 < np.std(a["y_dq"] - a["dq"]) < 3e-2
    # the belief is recorded before the tick's update: tick k holds what tick k-1 made of its readings
    np.testing.assert_array_equal(a["mu"][1:], a["y_q"][:-1])
    np.testing.assert_array_equal(a["mu"][0], exp.q0)
    np.testing.assert_allclose(a["q"][0], TRACKING_BASE_POSE + [0.3, 0, 0, 0, 0, 0, 0])
    assert a["t"].shape == (20,) and a["q"].shape == (20, 7) and a["reference"].shape == (20, 7)


def test_run_fast_path_equals_a_loop_of_pandasim_steps(panda):
    """run() lets MuJoCo clamp ctrl and accounts for the limits afterwards; PandaSim.step clips
    in Python: the trajectories and the time at the limit must be the same."""
    exp = E.collision_experiment(T=0.4)  # a reach into the post: contacts and obstacle events
    gains = dict(kp=np.r_[200.0, 35, 35, 15, 15, 12, 10])  # 160 N m asked of joint 1 at first: clipped
    traj = run(
        PID(**gains),
        Experiment(
            q0=exp.q0,
            reference=exp.reference,
            T=0.4,
            disturbance=exp.disturbance,
            setup=exp.setup,
            info=exp.info,
        ),
    )
    sim = PandaSim(panda)
    sim.reset(exp.q0)
    exp.setup(sim)
    pid = PID(**gains)
    pid.reset(exp.q0)
    qs = []
    for k in range(400):
        qs.append(sim.q)
        exp.disturbance(sim, k * 1e-3)
        sim.step(pid.step(sim.q, sim.dq, exp.reference, np.zeros(7)))
    np.testing.assert_array_equal(np.array(qs), traj["q"])
    np.testing.assert_allclose(sim.time_at_limit, traj["time_at_limit_s"], atol=1e-12)
    assert traj["time_at_limit_s"][0] > 0


def test_push_and_pull_move_the_arm_opposite_ways():
    exp = E.interaction_experiment(
        T=2.0, push=(0.1, 0.7), pull=(1.0, 1.6), hold=(5.0, 6.0), force_newton=30.0
    )
    traj = run(PID(), exp)
    t, dev = traj["t"], traj["q"][:, 2] - TRACKING_BASE_POSE[2]
    k_push, k_pull = np.searchsorted(t, 0.6), np.searchsorted(t, 1.5)
    assert abs(dev[k_push]) > 0.02 and abs(dev[k_pull]) > 0.02
    assert np.sign(dev[k_push]) == -np.sign(dev[k_pull])
    assert traj["force_body"][k_push] == load_panda().link_body(5)
    np.testing.assert_allclose(traj["force"][k_push, :3], -traj["force"][k_pull, :3])
    assert np.all(traj["force_body"][t < 0.1] == -1) and np.all(
        traj["force_body"][(t > 0.7) & (t < 1.0)] == -1
    )


def test_hold_pins_the_arm_at_the_displaced_pose_then_lets_go():
    traj, met = E.interaction(PID(), T=4.0, push=(9, 9.1), pull=(9.2, 9.3), hold=(0.5, 2.5), hold_ramp=0.3)
    t, q = traj["t"], traj["q"]
    held = (t > 1.0) & (t < 2.5)
    assert traj["hold_active"][held].all() and not traj["hold_active"][t > 2.6].any()
    target = TRACKING_BASE_POSE + [0, 0, 0.3, 0, 0, 0, 0]
    assert np.max(np.abs(q[held] - target)) < 0.02  # the PID pushes back with ~10 N m, the hold wins
    assert met["peak_torque_hold"][2] > 5.0
    assert abs(q[-1, 2] - TRACKING_BASE_POSE[2]) < 0.1  # back towards the set point after the release
    assert met["overshoot_rad"].shape == (7,) and np.all(met["overshoot_rad"] >= 0)


def test_obstacle_blocks_the_reach_while_present():
    traj, met = E.collision(PID(), T=2.0, obstacle_window=(0.0, 1.2))
    assert met["contact_time_s"] > 0.5 and met["first_contact_s"] < 0.5
    goal = traj["reference"][0]
    k = np.searchsorted(traj["t"], 1.1)
    assert abs(traj["q"][k, 0] - goal[0]) > 0.2  # stuck at the post, far from the goal
    assert abs(traj["q"][-1, 0] - goal[0]) < abs(traj["q"][k, 0] - goal[0])  # moves on once it is gone
    assert traj["obstacle_enabled"][k] and not traj["obstacle_enabled"][-1]
    assert set(met) >= {"e_ss", "settling_time_s", "overshoot_pct", "rmse_belief", "t_s"}


# --------------------------------------------------------------------------- baselines and metrics


def test_pid_tracks_better_than_zero_command():
    _, pid = E.tracking(PID(), joints=(1,), T=6.0)
    _, zero = E.tracking(ZeroTorque(), joints=(1,), T=6.0)
    _, imp = E.tracking(Impedance(), joints=(1,), T=6.0)
    assert pid["rmse_after_4s"][0] < 0.1 * zero["rmse_after_4s"][0]
    assert imp["rmse_after_4s"][0] < 0.1 * zero["rmse_after_4s"][0]
    assert zero["peak_torque"].max() == 0.0 and zero["rms_jerk"].max() == 0.0
    assert pid["peak_torque"][0] > 0 and np.all(np.isfinite(pid["rms_jerk"]))


def test_pid_integral_is_a_clamped_per_tick_sum():
    pid = PID(kp=0.0, kd=0.0, ki=1.0, n=7)
    pid.reset(np.zeros(7))
    for _ in range(300):
        u = pid.step(np.zeros(7), np.zeros(7), np.ones(7))
    np.testing.assert_allclose(u, 200.0)
    assert np.isnan(pid.free_energy) and np.isnan(pid.spe)


def test_tracking_metric_definitions():
    dt, t = 1e-3, np.arange(6000) * 1e-3
    u = np.zeros((6000, 7))
    u[:, 0] = np.arange(6000) * dt * 2.0  # a 2 N m/s ramp: rms rate 2
    traj = {
        "t": t,
        "q": np.zeros((6000, 7)),
        "reference": np.zeros((6000, 7)),
        "u": u,
        "dt": dt,
        "mu": np.zeros((6000, 7)),
        "time_at_limit_s": np.zeros(7),
    }
    traj["reference"][t >= 4.0, 1] = 0.5
    m = E.tracking_metrics(traj)
    assert m["rms_jerk"][0] == pytest.approx(2.0) and m["rmse_after_4s"][1] == pytest.approx(0.5)
    assert m["peak_torque"][0] == pytest.approx(u[-1, 0])


# --------------------------------------------------------------------------- video and benchmark


def test_render_video_writes_a_gif(tmp_path):
    from PIL import Image

    from factorgraph_ai.sims.panda.video import render_video

    traj, _ = E.interaction(PID(), T=0.6, push=(0.0, 0.6), hold=(5, 6))
    try:
        path = render_video(
            traj, "builtin", tmp_path / "push.gif", fps=20, seconds=0.5, width=160, height=120
        )
    except RuntimeError as exc:
        if "no OpenGL backend works" in str(exc):
            pytest.skip(f"no offscreen GL backend on this machine: {exc}")
        raise
    with Image.open(path) as im:
        assert im.size == (160, 120) and im.n_frames == 10
        assert np.asarray(im.convert("RGB")).std() > 5  # not a blank frame
    with pytest.raises(ValueError, match="unknown video format"):
        render_video(traj, "builtin", tmp_path / "x.avi", seconds=0.05)


_FALLBACK_SCRIPT = """
import mujoco  # imported before the sims: no MUJOCO_GL, so MuJoCo picks GLFW, which needs a display
from factorgraph_ai.sims.panda import experiments as E
from factorgraph_ai.models.baselines import PID
from factorgraph_ai.sims.panda.video import render_video
traj, _ = E.interaction(PID(), T=0.2, push=(0.0, 0.2))
print(render_video(traj, "builtin", {path!r}, fps=10, seconds=0.2, width=80, height=60))
"""


def test_render_video_falls_back_to_a_child_process_when_this_one_has_no_gl(tmp_path):
    import os
    import subprocess
    import sys

    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")
    }
    out = tmp_path / "fallback.gif"
    res = subprocess.run(
        [sys.executable, "-c", _FALLBACK_SCRIPT.format(path=str(out))],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    if res.returncode != 0 and "no OpenGL backend works" in res.stderr:
        pytest.skip("no offscreen GL backend on this machine")
    assert res.returncode == 0, res.stderr[-2000:]
    assert out.is_file() and out.stat().st_size > 0


def test_bench_panda_writes_its_figures(tmp_path):
    from factorgraph_ai.benchmarks import bench_panda

    out = tmp_path / "panda.json"
    args = types.SimpleNamespace(controller="pid", seconds=0.1, repeat=1, json=str(out))
    assert bench_panda.run(args) == 0
    figures = json.loads(out.read_text())
    assert figures["realtime_factor"] > 0 and figures["realtime_factor_zero_command"] > 0
    # one row per controller, the paper's first, with the controller's share of a tick
    assert list(figures["rows"]) == ["uaic", "aic", "uaic-horizon", "pid", "impedance", "zero"]
    limit = figures["limit"]["realtime_factor"]
    assert limit > 0 and figures["limit"]["us_per_tick"] == pytest.approx(1e3 / limit)
    for row in [*figures["rows"].values(), *figures["python_loop"].values()]:
        assert set(row) == {"realtime_factor", "us_per_tick", "controller_us", "fraction_of_limit"}
        assert row["realtime_factor"] > 0 and row["us_per_tick"] > 0 and row["controller_us"] >= 0
        assert row["fraction_of_limit"] == pytest.approx(row["realtime_factor"] / limit)
    assert list(figures["python_loop"]) == ["uaic", "aic"]
    assert figures["realtime_factor"] == figures["rows"]["uaic"]["realtime_factor"]
    assert figures["realtime_factor_zero_command"] == figures["rows"]["zero"]["realtime_factor"]
    assert figures["rows"]["zero"]["controller_us"] == 0.0
    # the 2-DOF MuJoCo arm's rows (issue 23): its own limit, the paper's controllers both ways
    arm = figures["arm2dof"]
    assert list(arm) == ["limit", "uaic", "uaic (python loop)", "aic", "aic (python loop)"]
    for row in arm.values():
        assert row["realtime_factor"] > 0
        assert row["fraction_of_limit"] == pytest.approx(
            row["realtime_factor"] / arm["limit"]["realtime_factor"]
        )


@pytest.mark.parametrize("clock", ["cpu", "process"])
def test_bench_panda_times_by_cpu_when_asked(tmp_path, clock, capsys):
    from factorgraph_ai.benchmarks import bench_panda

    out = tmp_path / "panda.json"
    args = types.SimpleNamespace(controller=None, seconds=0.05, repeat=1, json=str(out), clock=clock)
    assert bench_panda.run(args) == 0
    assert f"CPU time (--clock {clock})" in capsys.readouterr().out
    figures = json.loads(out.read_text())
    assert figures["clock"] == clock and figures["limit"]["realtime_factor"] > 0
    assert all(row["realtime_factor"] > 0 for row in figures["rows"].values())


def test_bench_panda_adds_a_controller_asked_for(tmp_path):
    from factorgraph_ai.benchmarks import bench_panda

    out = tmp_path / "panda.json"
    args = types.SimpleNamespace(controller="uaic-cc", seconds=0.05, repeat=1, json=str(out))
    assert bench_panda.run(args) == 0
    rows = ["uaic", "aic", "uaic-horizon", "pid", "impedance", "uaic-cc", "zero"]
    assert list(json.loads(out.read_text())["rows"]) == rows
