"""The Gymnasium environments: the standard checker passes, and the u-AIC drives each to a goal."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import factorgraph_ai.sims  # noqa: F401 - registers the environments
from factorgraph_ai.models import ControllerProtocol, make_controller
from factorgraph_ai.sims.arm2dof import simulate


@pytest.mark.parametrize("env_id", ["fgai/Arm2Dof-v0", "fgai/Panda-v0"])
def test_the_gymnasium_checker_passes(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # advice on unbounded Boxes: readings and torques are physical
        check_env(env.unwrapped)


def _drive(env, controller, goal, seconds):
    obs, info = env.reset(seed=0, options={"goal": goal})
    n = env.unwrapped.n
    controller.reset(info["q"], info["dq"])
    assert isinstance(controller, ControllerProtocol)
    for _ in range(int(round(seconds / 1e-3))):
        u = controller.step(obs[:n], obs[n:], goal)
        obs, reward, terminated, truncated, info = env.step(u)
        assert not terminated
    return info, reward


def test_the_uaic_on_the_arm_ends_where_simulate_ends():
    # the Table I u-AIC keeps a steady-state error on joint 2 (its integral is clamped), so the
    # reference is simulate() itself: same controller, same goal, its own noise and one-tick delay
    goal = np.array([0.5, -0.3])
    info, reward = _drive(gym.make("fgai/Arm2Dof-v0"), make_controller("uaic", "arm2dof"), goal, 20.0)
    reference = simulate(make_controller("uaic", "arm2dof"), goal=goal, T=20.0).q[-1]
    np.testing.assert_allclose(info["q"], reference, atol=2e-3)
    assert abs(info["q"][0] - goal[0]) < 1e-3
    assert reward == pytest.approx(-np.sum((info["q"] - goal) ** 2))


def test_the_uaic_reaches_a_goal_on_the_panda():
    env = gym.make("fgai/Panda-v0")
    goal = np.asarray(factorgraph_ai.sims.panda.TRACKING_BASE_POSE) + np.array([0.2, 0, 0, 0, 0, 0, 0])
    info, _ = _drive(env, make_controller("uaic", "panda"), goal, 4.0)
    assert abs(info["q"][0] - goal[0]) < 0.02
    assert info["contact_force"] == 0.0


def test_a_bad_goal_or_action_is_named():
    env = gym.make("fgai/Panda-v0").unwrapped
    with pytest.raises(ValueError, match=r"options\['goal'\] must be 7 finite joint angles"):
        env.reset(options={"goal": [0.0, 1.0]})
    env.reset(seed=1)
    with pytest.raises(ValueError, match="the action must be 7 finite torques"):
        env.step(np.full(7, np.nan))


def test_truncation_at_T():
    env = gym.make("fgai/Arm2Dof-v0", T=0.005).unwrapped
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[3] for _ in range(5)]
    assert flags == [False, False, False, False, True]
