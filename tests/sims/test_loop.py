"""The one closed loop (sims/loop.py): its tick order, the delay, goals, collision windows, and
the Panda's fast path (MuJoCo views) against its plain sense()/step() path."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from factorgraph_ai.sims import panda
from factorgraph_ai.sims.loop import ClosedLoop, CollisionWindows, Goals, Hooks, Tape


class Log:
    """A plant and a controller that write down what happens, in order."""

    def __init__(self) -> None:
        self.events: list = []
        self.batch, self.dt = 1, 0.5
        self.q = self.dq = np.zeros((1, 1))

    def sense(self):
        self.events.append("sense")
        return self.q.copy(), self.q.copy()

    def step(self, u, blocked=None):
        self.events.append(("plant", float(np.asarray(u).ravel()[0]), blocked))

    def controller_step(self, y_q, y_dq, goal, goal_velocity=None):
        self.events.append(("controller", float(goal), goal_velocity))
        return np.array([[10.0 + len([e for e in self.events if e == "sense"])]])


def _hooks(log: Log) -> Hooks:
    return Hooks(
        readings=lambda k, y_q, y_dq: (log.events.append(("readings", k)), (y_q, y_dq))[1],
        disturbance=lambda k: log.events.append(("disturbance", k)),
        before=lambda k: log.events.append(("before", k)),
        after=lambda k, u: (log.events.append(("after", k)), u)[1],
        blocked=lambda k: f"blocked {k}",
    )


class _Controller:
    def __init__(self, log: Log) -> None:
        self.step = log.controller_step


def test_one_tick_runs_its_steps_in_order_and_the_delay_holds_one_command():
    log = Log()
    goals = Goals.arrays(np.array([1.0, 2.0]), np.array([0.1, 0.2]))
    ClosedLoop(_Controller(log), log, goals, dt=log.dt, hooks=_hooks(log), delay=True).run(2)
    tick = ["sense", ("readings", 0), ("disturbance", 0), ("before", 0)]
    tick += [("controller", 1.0, 0.1), ("after", 0)]
    assert log.events[:7] == tick + [("plant", 0.0, "blocked 0")]  # u_{-1} = 0 reaches the plant
    assert log.events[7:] == [
        "sense", ("readings", 1), ("disturbance", 1), ("before", 1), ("controller", 2.0, 0.2), ("after", 1),
        ("plant", 11.0, "blocked 1"),  # tick 0's command
    ]  # fmt: skip


def test_without_delay_the_plant_gets_this_ticks_command_and_after_can_change_it():
    log = Log()
    hooks = Hooks(after=lambda k, u: -u)
    ClosedLoop(_Controller(log), log, Goals.constant(3.0), dt=log.dt, hooks=hooks).run(2)
    assert [e for e in log.events if e[0] == "plant"] == [("plant", -11.0, None), ("plant", -12.0, None)]


def test_periodic_runs_every_1024_ticks():
    log, seen = Log(), []
    hooks = Hooks(periodic=seen.append)
    ClosedLoop(_Controller(log), log, Goals.constant(0.0), dt=1.0, hooks=hooks).run(2100)
    assert seen == [1023, 2047]


def test_goals_rows_and_their_errors():
    t = np.arange(3) * 0.1
    goal, velocity = Goals.schedule(lambda t: (np.sin(t)[:, None], None)).rows(t)
    assert np.array_equal(np.array(goal), np.sin(t)[:, None]) and velocity == [None] * 3
    assert Goals.constant([1.0, 2.0], None).rows(t)[0] == [[1.0, 2.0]] * 3
    with pytest.raises(ValueError, match="one row per tick"):
        Goals.arrays(np.zeros((2, 1)), None).rows(t)


def test_a_tape_with_noise_needs_a_mujoco_port():
    log = Log()
    tape = Tape.empty(1, 1, noise=np.zeros((1, 2, 1)))
    with pytest.raises(ValueError, match="MuJoCo port"):
        ClosedLoop(_Controller(log), log, Goals.constant(0.0), dt=1.0, tape=tape)


def test_a_tape_records_the_readings_beliefs_and_commands_of_a_plant_without_port():
    log = Log()
    ctl = _Controller(log)
    ctl.mu, ctl.mu_p, ctl.free_energy, ctl.spe = np.ones((1, 1)), 2 * np.ones((1, 1)), 3.0, 4.0
    tape = Tape.empty(2, 1)
    ClosedLoop(ctl, log, Goals.constant(0.0), dt=1.0, tape=tape).run(2)
    assert tape.mu.tolist() == [[1.0], [1.0]] and tape.mu_p.tolist() == [[2.0], [2.0]]
    assert tape.u.tolist() == [[11.0], [12.0]] and tape.free_energy.tolist() == [3.0, 3.0]
    assert tape.state.tolist() == tape.reading.tolist() == [[[0.0], [0.0]]] * 2


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 5), st.floats(0, 2)), min_size=1, max_size=6),
    st.floats(0, 8),
)
def test_collision_windows_block_exactly_the_trials_inside_their_window(windows, t):
    start = np.array([w[0] for w in windows])
    duration = np.array([w[1] for w in windows])
    blocked = CollisionWindows.of((start, duration), len(windows), 1e-3).at(t)
    expected = (start < t) & (t < start + duration)
    if blocked is None:
        assert not expected.any()
    else:
        assert np.array_equal(blocked, expected)


def test_collision_windows_refuse_a_negative_duration():
    with pytest.raises(ValueError, match="durations >= 0"):
        CollisionWindows.of((1.0, -0.5), 2, 1e-3)


@pytest.mark.parametrize("name", ["uaic", "pid"])
def test_the_panda_fast_path_equals_its_sense_and_step_path(monkeypatch, name):
    exp = panda.interaction_experiment(T=1.2) if name == "pid" else panda.tracking_experiment((1,), T=0.4)
    exp.noise_q, exp.noise_dq = 1e-4, 2e-3
    fast = panda.run(panda.panda_controller(name), exp, seed=4)
    monkeypatch.setattr(panda.PandaSim, "port", lambda self: None)  # the loop falls back to sense()/step()
    plain = panda.run(panda.panda_controller(name), exp, seed=4)
    for key, value in fast.items():
        if isinstance(value, np.ndarray) and value.dtype.kind == "f":
            np.testing.assert_allclose(plain[key], value, rtol=0, atol=1e-12, err_msg=key)
