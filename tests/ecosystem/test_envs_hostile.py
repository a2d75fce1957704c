"""Hostile input to the Gymnasium envs and the one loop (found by an independent probe): bad
options, actions, goals, ticks and collision windows get a named error, never a silent default."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import factorgraph_ai as fgai
from factorgraph_ai.sims import loop

gym = pytest.importorskip("gymnasium")
import factorgraph_ai.sims  # noqa: E402,F401  (registers the envs)

FAST = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def arm():
    env = gym.make("fgai/Arm2Dof-v0").unwrapped  # our env itself: the checks are its own
    yield env
    env.close()


@FAST
@given(st.text(min_size=1, max_size=6).filter(lambda k: k != "goal"))
def test_an_unknown_reset_option_is_refused_not_ignored(arm, key):
    with pytest.raises(ValueError, match="unknown key"):
        arm.reset(seed=0, options={key: 1.0})


@pytest.mark.parametrize("options", ["goal", ["goal"], 3])
def test_options_that_are_no_dict_are_refused(arm, options):
    with pytest.raises(ValueError, match="options must be a dict"):
        arm.reset(seed=0, options=options)


@pytest.mark.parametrize("action", [np.zeros(2, dtype=complex), "0 0", None, [np.nan, 0.0]])
def test_an_action_that_is_not_two_real_torques_is_refused(arm, action):
    arm.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        arm.step(action)


@FAST
@given(st.lists(st.floats(-10, 10), min_size=2, max_size=2))
def test_a_good_goal_is_kept_and_a_good_action_steps(arm, goal):
    obs, info = arm.reset(seed=0, options={"goal": goal})
    assert np.array_equal(info["goal"], goal)
    obs, reward, *_ = arm.step(np.zeros(2))
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)


def test_the_panda_refuses_an_unknown_option():
    env = gym.make("fgai/Panda-v0")
    try:
        with pytest.raises(ValueError, match=r"unknown key.*reads \['goal', 'q0'\]"):
            env.reset(seed=0, options={"q_0": np.zeros(7)})
        with pytest.raises(ValueError, match="options\\['q0'\\]"):
            env.reset(seed=0, options={"q0": np.full(7, np.nan)})
    finally:
        env.close()


@FAST
@given(st.one_of(st.just(float("nan")), st.just(float("inf")), st.text(max_size=2), st.none()))
def test_a_goal_that_is_no_finite_number_is_refused(goal):
    with pytest.raises(fgai.DataError, match="Goals.constant: the goal"):
        loop.Goals.constant(np.full(2, goal) if isinstance(goal, float) else goal)
    rows = lambda t: (np.full((len(t), 2), np.nan), None)  # noqa: E731
    with pytest.raises(fgai.DataError, match="goal rows"):
        loop.Goals.schedule(rows).rows(np.arange(3) * 1e-3)


@FAST
@given(
    st.one_of(
        st.integers(max_value=-1),
        st.booleans(),
        st.floats(-1e6, 1e6).filter(lambda v: not v.is_integer()),  # 3.0 is taken as 3
        st.sampled_from([float("nan"), float("inf")]),
        st.text(max_size=2),
    )
)
def test_ticks_that_are_no_whole_number_are_refused(ticks):
    with pytest.raises(ValueError, match="ticks .*whole number"):
        loop.Tape.empty(ticks, 2)


@FAST
@given(st.integers(2, 5), st.integers(2, 6))
def test_collision_windows_of_the_wrong_length_are_named(batch, size):
    if size == batch:
        windows = loop.CollisionWindows.of((0.1, np.full(size, 0.2)), batch, 1e-3)
        assert windows.end.shape == (batch,)
        return
    with pytest.raises(ValueError, match=f"collision duration has {size} values"):
        loop.CollisionWindows.of((0.1, np.full(size, 0.2)), batch, 1e-3)


class _Still:
    """Stands for a plant and a controller: the checks run before either is used."""

    q = np.zeros((1, 2))
    sense = step = None


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(dt=0.0), r"dt \(s\) is 0; it must be > 0"),
        (dict(dt=float("nan")), r"dt \(s\) is nan"),
        (dict(goals="g"), "goals must be a Goals"),
    ],
)
def test_a_closed_loop_with_bad_settings_is_refused(kwargs, message):
    kwargs = dict(dict(goals=loop.Goals.constant(np.zeros((1, 2))), dt=1e-3), **kwargs)
    with pytest.raises(ValueError, match=message):
        loop.ClosedLoop(None, _Still(), **kwargs)


def test_a_first_command_of_the_wrong_shape_is_refused():
    goals = loop.Goals.constant(np.zeros((1, 2)))
    lp = loop.ClosedLoop(_Still(), _Still(), goals, dt=1e-3, delay=True, u0=np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"u0 has shape \(1, 3\)"):
        lp.run(1)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["bench", "online", "--json", "."], "is a folder"),
        (["bench", "graph", "--json", "no/such/folder/x.json"], "does not exist"),
        (["bench", "graph", "--repeat", "0"], "at least 1 round"),
    ],
)
def test_a_bench_target_or_round_count_that_cannot_work_is_refused_before_the_run(argv, message, capsys):
    from factorgraph_ai.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


@FAST
@given(st.integers(1, 4), st.integers(0, 3))
def test_a_tape_of_another_shape_or_too_few_rows_is_refused(batch, short):
    if batch == 1 and short == 0:  # a batch of one writes into the unbatched rows: it fits
        return

    class Batched(_Still):
        q = np.zeros((batch, 2))

    goals = loop.Goals.constant(np.zeros((batch, 2)))
    lp = loop.ClosedLoop(_Still(), Batched(), goals, dt=1e-3, tape=loop.Tape.empty(5 - short, 2))
    with pytest.raises(ValueError, match="the Tape holds"):
        lp.run(5)
