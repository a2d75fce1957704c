"""The u-AIC in a Gymnasium loop: fgai/Arm2Dof-v0, the paper's 2-DOF arm, driven to a goal.
Any controller with the ControllerProtocol (reset / step / mu / ...) plugs in the same way."""

import gymnasium as gym
import numpy as np

import factorgraph_ai.sims  # noqa: F401 - registers fgai/Arm2Dof-v0 and fgai/Panda-v0
from factorgraph_ai.models import make_controller


def main(seconds: float = 5.0) -> dict:
    env = gym.make("fgai/Arm2Dof-v0")
    goal = np.array([0.5, -0.3])
    obs, info = env.reset(seed=0, options={"goal": goal})
    controller = make_controller("uaic", "arm2dof")
    controller.reset(info["q"], info["dq"])
    for _ in range(int(seconds / 1e-3)):
        obs, reward, terminated, truncated, info = env.step(controller.step(obs[:2], obs[2:], goal))
    print(f"after {seconds:g} s: q = {info['q'].round(4)} (goal {goal}), reward {reward:.2e}")
    return {"q": info["q"], "goal": goal}


if __name__ == "__main__":
    main()
