"""simulate(): protocol, delay, blocking, batching, recording, files, and the two plants."""

import os
import sys

import numpy as np
import pytest

from factorgraph_ai.sims.arm2dof.plant import Q0, Arm2Dof
from factorgraph_ai.sims.arm2dof.simulate import Trajectory, TrajectoryFileError, simulate
from factorgraph_ai.sims.arm2dof.trials import load_trials
from factorgraph_ai.sims.metrics import MetricAccumulator

FIGURE_GOAL = np.array([-0.2, 0.3])


class PD:
    """A tiny controller with the models package's interface: PD on the readings, the
    readings as beliefs, and a quadratic "free energy"."""

    def __init__(self, kp=250.0, kd=60.0, ki=0.0):
        self.kp, self.kd, self.ki = kp, kd, ki
        self.resets = []

    def reset(self, q0, dq0):
        self.resets.append((np.array(q0), np.array(dq0)))
        self.mu = np.array(q0, dtype=float)
        self.mu_p = np.array(dq0, dtype=float)
        self.integral = np.zeros_like(self.mu)
        self.free_energy = np.zeros(self.mu.shape[:-1])
        self.spe = np.zeros(self.mu.shape[:-1])

    def step(self, y_q, y_dq, goal, goal_velocity=None):
        e = goal - y_q
        self.integral = self.integral + 1e-3 * e
        self.mu, self.mu_p = y_q.copy(), y_dq.copy()
        self.spe = np.sum(e * e, axis=-1)
        self.free_energy = 0.5 * self.spe
        v = 0.0 if goal_velocity is None else goal_velocity
        return self.kp * e + self.kd * (v - y_dq) + self.ki * self.integral


def test_trajectory_shapes_and_time_grid():
    goal = np.array([[0.2, -0.3], [1.0, 0.5], [-0.5, 0.0]])
    ctl = PD()
    tr = simulate(ctl, "analytic", goal, T=0.5)
    assert tr.t.shape == (500,) and tr.t[1] == 1e-3 and tr.t[-1] == pytest.approx(0.499)
    for name in ("q", "dq", "u", "mu", "mu_p"):
        assert getattr(tr, name).shape == (3, 500, 2), name
    assert tr.free_energy.shape == (3, 500) and tr.spe.shape == (3, 500)
    assert tr.batched and tr.batch == 3 and tr.T == pytest.approx(0.5)
    # reset got the start state; the first recorded state is the start state.
    np.testing.assert_array_equal(ctl.resets[0][0], np.tile(Q0, (3, 1)))
    np.testing.assert_array_equal(tr.q[:, 0], np.tile(Q0, (3, 1)))
    np.testing.assert_array_equal(tr.dq[:, 0], 0.0)
    np.testing.assert_allclose(tr.free_energy, 0.5 * tr.spe)


def test_plant_uses_the_previous_ticks_torque():
    goal = np.array([[0.4, -0.2], [-1.0, 1.0]])
    tr = simulate(PD(), "analytic", goal, T=0.2, noise_std=0)
    plant = Arm2Dof(2, noise_std=0)
    N = tr.t.size
    for i in range(N - 1):
        u_applied = np.zeros((2, 2)) if i == 0 else tr.u[:, i - 1]
        qdd = plant.acceleration(u_applied, tr.q[:, i], tr.dq[:, i])
        np.testing.assert_allclose(tr.q[:, i + 1], tr.q[:, i] + 1e-3 * tr.dq[:, i], rtol=0, atol=1e-14)
        np.testing.assert_allclose(tr.dq[:, i + 1], tr.dq[:, i] + 1e-3 * qdd, rtol=0, atol=1e-12)
    # The very first step is torque-free: the arm hangs at its equilibrium, so nothing moves.
    np.testing.assert_allclose(tr.q[:, 1], tr.q[:, 0], atol=1e-15)
    np.testing.assert_allclose(tr.dq[:, 1], 0.0, atol=1e-12)
    assert np.abs(tr.u[:, 0]).max() > 1.0 and np.abs(tr.dq[:, 2]).max() > 0


def test_collision_window_freezes_exactly():
    goal = np.array([[0.4, -0.2], [-1.0, 1.0], [0.5, 0.5]])
    tc = np.array([0.3, 0.0, 0.7])
    dur = np.array([0.25, 0.4, 0.0])
    tr = simulate(PD(), "analytic", goal, T=1.0, collision=(tc, dur), noise_std=0)
    t = tr.t
    for b in range(3):
        blocked = (tc[b] < t[:-1]) & (t[:-1] < tc[b] + dur[b])
        # A blocked step keeps q and leaves q' = 0 ...
        np.testing.assert_array_equal(tr.q[b, 1:][blocked], tr.q[b, :-1][blocked])
        np.testing.assert_array_equal(tr.dq[b, 1:][blocked], 0.0)
        # ... and a free step moves (the arm is under way; q lags q' by one step).
        free = ~blocked & (t[:-1] > 0.05)
        moved = np.any(tr.q[b, 1:] != tr.q[b, :-1], axis=1) | np.any(tr.dq[b, 1:] != tr.dq[b, :-1], axis=1)
        assert np.all(moved[free])
    assert tr.collision_start.tolist() == tc.tolist() and tr.collision_duration.tolist() == dur.tolist()
    # Scalars broadcast to every trial.
    tr2 = simulate(PD(), "analytic", goal, T=1.0, collision=(0.3, 0.25), noise_std=0)
    np.testing.assert_array_equal(tr2.q[0], tr.q[0])


def test_unbatched_goal_has_no_batch_axis_and_equals_batch_of_one():
    ctl = PD()
    one = simulate(ctl, "analytic", FIGURE_GOAL, T=0.3, seed=3)
    assert ctl.resets[0][0].shape == (2,)
    assert one.q.shape == (300, 2) and one.free_energy.shape == (300,) and not one.batched
    batch = simulate(PD(), "analytic", FIGURE_GOAL[None], T=0.3, seed=3)
    np.testing.assert_array_equal(one.q, batch.q[0])
    np.testing.assert_array_equal(one.u, batch.u[0])
    m = one.metrics()
    assert np.ndim(m["e_ss"]) == 0


def test_batch_equals_loop_of_single_trials_with_noise():
    trials = load_trials(collision=True)
    goal = trials["goal"][:4]
    coll = (trials["collision_start"][:4] / 10, trials["collision_duration"][:4] / 10)
    batch = simulate(PD(ki=30.0), "analytic", goal, T=0.8, collision=coll, seed=7)
    for b in range(4):
        single = simulate(
            PD(ki=30.0), "analytic", goal[b], T=0.8, collision=(coll[0][b], coll[1][b]), seed=7, trial_ids=[b]
        )
        np.testing.assert_array_equal(single.q, batch.q[b])
        np.testing.assert_array_equal(single.mu, batch.mu[b])


def test_noise_seed_reproducibility():
    goal = np.array([[0.1, 0.2], [0.3, 0.4]])
    a = simulate(PD(), "analytic", goal, T=0.2, seed=5)
    b = simulate(PD(), "analytic", goal, T=0.2, seed=5)
    c = simulate(PD(), "analytic", goal, T=0.2, seed=6)
    np.testing.assert_array_equal(a.mu, b.mu)
    assert not np.array_equal(a.mu, c.mu)
    # The PD controller's belief is its last reading; the record holds the belief at the
    # start of each tick (before the update), i.e. the reading of the previous tick.
    np.testing.assert_array_equal(a.mu[:, 0], a.q[:, 0])  # reset to the true start state
    assert abs(np.std(a.mu[:, 1:] - a.q[:, :-1]) - 1e-3) < 1e-4
    assert abs(np.std(a.mu_p[:, 1:] - a.dq[:, :-1]) - 1e-3) < 1e-4


def test_record_false_with_accumulator_gives_the_recorded_metrics():
    trials = load_trials(collision=True)
    goal, tc, dur = (
        trials["goal"][:6],
        trials["collision_start"][:6] / 3,
        trials["collision_duration"][:6] / 3,
    )
    full = simulate(PD(ki=50.0), "analytic", goal, T=3.0, collision=(tc, dur), seed=1)
    acc = MetricAccumulator(goal, tc, T=3.0)
    lean = simulate(
        PD(ki=50.0), "analytic", goal, T=3.0, collision=(tc, dur), seed=1, record=False, accumulators=acc
    )
    assert lean.q.shape == (6, 0, 2) and lean.t.shape == (0,)
    np.testing.assert_array_equal(lean.q_final, full.q_final)
    want = full.metrics()
    got = acc.result()
    for k in ("e_ss", "overshoot_pct", "settling_time_s", "t_s", "settled"):
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    np.testing.assert_allclose(got["rmse_belief"], want["rmse_belief"], rtol=1e-12)
    with pytest.raises(ValueError, match="record=False"):
        lean.metrics()


def test_callback_and_several_accumulators():
    seen = []

    class Count:
        n = 0

        def update(self, t, q, dq, u, mu):
            assert q.shape == (1, 2) and mu.shape == (1, 2)
            self.n += 1

    a, b = Count(), Count()
    simulate(
        PD(),
        "analytic",
        FIGURE_GOAL,
        T=0.05,
        accumulators=[a, b],
        callback=lambda i, t, *rest: seen.append((i, t)),
    )
    assert a.n == b.n == 50 and [s[0] for s in seen] == list(range(50))
    assert seen[-1][1] == pytest.approx(0.049)


def test_progress_bar_on_a_terminal_only(capsys, monkeypatch):
    simulate(PD(), "analytic", FIGURE_GOAL, T=0.05, progress=True)
    assert "tick" not in capsys.readouterr().err  # captured stderr is not a terminal: no bar
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    simulate(PD(), "analytic", FIGURE_GOAL, T=0.05, progress=True)
    assert "tick" in capsys.readouterr().err


def test_bad_arguments():
    with pytest.raises(ValueError, match="goal"):
        simulate(PD(), "analytic", [1.0, 2.0, 3.0], T=0.1)
    with pytest.raises(ValueError, match="plant"):
        simulate(PD(), "bullet", FIGURE_GOAL, T=0.1)
    with pytest.raises(ValueError, match="collision"):
        simulate(PD(), "analytic", FIGURE_GOAL, T=0.1, collision=1.0)
    with pytest.raises(ValueError, match="T"):
        simulate(PD(), "analytic", FIGURE_GOAL, T=-1.0)


# ---------------------------------------------------------------------- files


def test_npz_round_trip(tmp_path):
    tr = simulate(PD(), "analytic", np.array([[0.1, 0.2], [0.5, -0.5]]), T=0.1, collision=(0.02, 0.03))
    tr.extra["note"] = np.array([1.0, 2.0])
    path = tmp_path / "run.npz"
    assert tr.save(path) == str(path)
    back = Trajectory.load(path)
    for name in (
        "t",
        "q",
        "dq",
        "u",
        "mu",
        "mu_p",
        "free_energy",
        "spe",
        "goal",
        "collision_start",
        "q_final",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name), err_msg=name)
    assert back.plant == "analytic" and back.dt == tr.dt and back.T == tr.T
    np.testing.assert_array_equal(back.extra["note"], [1.0, 2.0])
    # Overwrite in place, no temporary left behind.
    tr.save(path)
    assert sorted(os.listdir(tmp_path)) == ["run.npz"]


def test_load_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.npz"
    with pytest.raises(TrajectoryFileError, match="nope.npz"):
        Trajectory.load(missing)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"this is not a zip file")
    with pytest.raises(TrajectoryFileError, match="junk.npz"):
        Trajectory.load(junk)
    partial = tmp_path / "partial.npz"
    np.savez(partial, t=np.zeros(3))
    with pytest.raises(TrajectoryFileError, match="partial.npz.*lacks"):
        Trajectory.load(partial)


def test_save_failure_leaves_no_half_file(tmp_path, monkeypatch):
    tr = simulate(PD(), "analytic", FIGURE_GOAL, T=0.02)

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        tr.save(tmp_path / "x.npz")
    assert os.listdir(tmp_path) == []


# ---------------------------------------------------------------------- trials data


def test_packaged_trials():
    free = load_trials(collision=False)
    coll = load_trials(collision=True)
    for d in (free, coll):
        assert d["goal"].shape == (100, 2)
        assert np.all(np.abs(d["goal"]) <= 1.57)
        assert d["trial"].tolist() == list(range(1, 101))
    assert np.all(free["collision_start"] == 0) and np.all(free["collision_duration"] == 0)
    assert np.all((coll["collision_start"] >= 0) & (coll["collision_start"] <= 3))
    assert np.all((coll["collision_duration"] >= 1) & (coll["collision_duration"] <= 3))
    np.testing.assert_array_equal(coll["goal"][0], [-1.5089992130684355, -0.7103955545826144])
    assert coll["collision_start"][0] == 1.576578208086358
    np.testing.assert_array_equal(free["goal"][0], [0.8667982554831324, -0.7430421947729053])


# ---------------------------------------------------------------------- MuJoCo


def test_mujoco_and_analytic_agree_on_the_figure_case():
    # Same controller closed loop on each plant, zero noise, 10 s.
    a = simulate(PD(), "analytic", FIGURE_GOAL, T=10.0, noise_std=0)
    m = simulate(PD(), "mujoco", FIGURE_GOAL, T=10.0, noise_std=0)
    diff = np.abs(a.q - m.q).max()
    assert diff < 1e-2, diff
    assert m.plant == "mujoco"
    assert np.abs(a.q[-1] - a.q[0]).max() > 1.0  # the arm really travelled


def test_mujoco_obstacle_blocks_like_the_freeze_within_a_few_mrad():
    goal = np.array([[-0.2, 0.3], [0.8, -1.0]])
    coll = (np.array([0.5, 0.8]), np.array([1.0, 0.6]))
    a = simulate(PD(), "analytic", goal, T=2.5, collision=coll, noise_std=0)
    m = simulate(PD(), "mujoco", goal, T=2.5, collision=coll, noise_std=0)
    for b in range(2):
        inside = (a.t > coll[0][b] + 0.2) & (a.t < coll[0][b] + coll[1][b])
        assert np.abs(m.dq[b][inside]).max() < 0.02
        assert np.abs(m.q[b][inside] - a.q[b][inside]).max() < 1e-2
    # Free again afterwards: both plants move on toward the goal.
    assert np.abs(m.q[:, -1] - a.q[:, -1]).max() < 3e-2
