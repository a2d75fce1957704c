"""The Gymnasium environments: the standard checker passes, and the u-AIC drives each to a goal."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import factorgraph_ai.sims  # noqa: F401 - registers the environments
from factorgraph_ai.models import ControllerProtocol, make_controller
from factorgraph_ai.sims.arm2dof import simulate

#: The two pieces of advice gymnasium's own MuJoCo envs also get: torques are physical, not
#: normalised to [-1, 1], and sensor readings have no natural bound.
ALLOWED_ADVICE = (
    "symmetric and normalized",
    "observation space minimum value is -infinity",
    "observation space maximum value is infinity",
)


@pytest.mark.parametrize("env_id", ["fgai/Arm2Dof-v0", "fgai/Panda-v0"])
def test_the_gymnasium_checker_passes_with_only_the_mujoco_envs_advice(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    messages = [str(w.message) for w in caught]
    unexpected = [m for m in messages if not any(a in m for a in ALLOWED_ADVICE)]
    assert unexpected == []


@pytest.mark.parametrize("env_id", ["fgai/Arm2Dof-v0", "fgai/Panda-v0"])
def test_frames_come_at_the_stated_fps_from_rgb_array(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    assert env.metadata["render_fps"] == 30
    env.reset(seed=0)
    first = env.render()
    for _ in range(300):
        env.step(env.action_space.sample() * 0.05)
    later = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert first.std() > 5 and np.abs(first.astype(int) - later.astype(int)).max() > 0  # it moved


def test_record_video_writes_an_mp4_of_the_panda(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    folder = tmp_path / "videos"  # a new folder: RecordVideo warns when it would overwrite one
    env = RecordVideo(
        gym.make("fgai/Panda-v0", render_mode="rgb_array", width=160, height=120, max_episode_steps=60),
        str(folder),
        episode_trigger=lambda i: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    truncated = False
    while not truncated:
        _, _, _, truncated, _ = env.step(np.zeros(7))
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_make_vec_steps_two_arms_and_sees_the_time_limit():
    envs = gym.make_vec("fgai/Arm2Dof-v0", num_envs=2, vectorization_mode="sync", max_episode_steps=3)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (2, 4)
    flags = [envs.step(np.zeros((2, 2)))[3].tolist() for _ in range(3)]
    assert flags == [[False, False], [False, False], [True, True]]
    envs.close()


def test_the_arm_action_space_is_bounded_and_random_actions_move_the_arm():
    from factorgraph_ai.sims.envs import ARM_TORQUE_BOUND

    env = gym.make("fgai/Arm2Dof-v0")
    assert np.all(np.isfinite(env.action_space.low)) and np.all(env.action_space.high == ARM_TORQUE_BOUND)
    env.action_space.seed(0)
    obs, info = env.reset(seed=0)
    q0 = info["q"]
    for _ in range(300):
        obs, _, _, _, info = env.step(env.action_space.sample())
    assert np.abs(info["q"] - q0).max() > 0.1


def test_a_torque_outside_the_box_is_clipped_and_reported():
    env = gym.make("fgai/Arm2Dof-v0").unwrapped
    env.reset(seed=0, options={"goal": [0.0, 0.0]})
    assert env.step(np.zeros(2))[4]["action_clipped"] is False
    assert env.step(np.array([5e3, 0.0]))[4]["action_clipped"] is True


def test_the_table1_torques_fit_the_arm_bound():
    # the bound must not change what the paper's controllers do: their largest torque, the
    # u-AIC's step response at the largest Table I goal, stays inside it
    from factorgraph_ai.sims.envs import ARM_TORQUE_BOUND

    goal = np.array([np.pi / 2, -np.pi / 2])  # the largest goal the env draws, beyond Table I's
    for name in ("uaic", "aic"):
        u = simulate(make_controller(name, "arm2dof"), goal=goal, T=0.3).u
        assert np.abs(u).max() < ARM_TORQUE_BOUND


def test_the_info_keys_are_the_same_after_reset_and_step():
    for env_id in ("fgai/Arm2Dof-v0", "fgai/Panda-v0"):
        env = gym.make(env_id)
        _, info0 = env.reset(seed=0)
        _, _, _, _, info1 = env.step(np.zeros(env.action_space.shape))
        assert set(info0) == set(info1)


def test_human_mode_without_a_display_is_refused_clearly(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    from factorgraph_ai.sims.envs import Arm2DofEnv, PandaEnv

    with pytest.raises(ValueError, match="needs a display"):
        Arm2DofEnv(render_mode="human")
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        PandaEnv(render_mode="ansi")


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


def test_truncation_comes_from_the_registered_time_limit():
    assert gym.spec("fgai/Arm2Dof-v0").max_episode_steps == 20_000
    assert gym.spec("fgai/Panda-v0").max_episode_steps == 10_000
    env = gym.make("fgai/Arm2Dof-v0", max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[3] for _ in range(5)]
    assert flags == [False, False, False, False, True]
