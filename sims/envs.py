"""The paper's two robots as Gymnasium environments: ``fgai/Arm2Dof-v0`` and ``fgai/Panda-v0``.

Both register when :mod:`factorgraph_ai.sims` is imported and Gymnasium is installed
(``pip install 'factorgraph-ai[gym]'``)::

    import gymnasium as gym
    import factorgraph_ai.sims  # registers the environments

    env = gym.make("fgai/Panda-v0")
    obs, info = env.reset(seed=0, options={"goal": goal})   # obs = [y_q (7), y_dq (7)]
    obs, reward, terminated, truncated, info = env.step(torque)

- Observation: the noisy sensor readings ``[q (n), dq (n)]``, as the controllers see them.
- Action: the joint torques, bounded by the model's torque limits (the Panda's 87/12 N m;
  the paper's 2-DOF arm has none, so its Box is unbounded).
- Reward: minus the squared position error to the goal, ``-|q - q_goal|^2`` (rad^2).
- ``info``: the true state ``q``, ``dq``, the ``goal``, the time ``t``, and the contacts
  (the Panda's ``contact_force`` in N, the 2-DOF arm's ``blocked`` flag of the collision).
- An episode is truncated at ``T`` seconds (20 s for the arm, as in Table I; 10 s for the
  Panda); it never terminates on its own. A torque is applied in the step it is given:
  the one-tick delay of :func:`factorgraph_ai.sims.arm2dof.simulate` is the caller's choice.

Any :class:`factorgraph_ai.models.ControllerProtocol` drives them:
``u = controller.step(obs[:n], obs[n:], goal)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .arm2dof import make_plant
from .loop import CollisionWindows
from .panda import TRACKING_BASE_POSE, PandaSim, load_panda

__all__ = ["Arm2DofEnv", "PandaEnv", "register_environments", "ENV_IDS"]

ENV_IDS = ("fgai/Arm2Dof-v0", "fgai/Panda-v0")


class _JointEnv(gym.Env):
    """Shared bookkeeping: goal, observation of noisy readings, reward, truncation."""

    metadata = {"render_modes": []}
    n: int

    def _spaces(self, limits: np.ndarray) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (2 * self.n,), np.float64)
        self.action_space = spaces.Box(-limits, limits, (self.n,), np.float64)

    def _goal_from(self, options: dict | None, default: np.ndarray) -> np.ndarray:
        goal = np.asarray((options or {}).get("goal", default), dtype=np.float64)
        if goal.shape != (self.n,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"options['goal'] must be {self.n} finite joint angles [rad], got {goal!r}")
        return goal

    def _action(self, action: Any) -> np.ndarray:
        u = np.asarray(action, dtype=np.float64)
        if u.shape != (self.n,) or not np.all(np.isfinite(u)):
            raise ValueError(f"the action must be {self.n} finite torques [N m], got {u!r}")
        return u

    def _observation(self, y_q: np.ndarray, y_dq: np.ndarray) -> np.ndarray:
        return np.concatenate([y_q, y_dq]).astype(np.float64)

    def _reward(self, q: np.ndarray) -> float:
        return -float(np.sum((q - self.goal) ** 2))


class Arm2DofEnv(_JointEnv):
    """The paper's 2-DOF arm (analytic or MuJoCo plant), optionally blocked for a while.

    ``collision=(t_c, duration)`` freezes the arm over that window, as in Table I's collision rows.
    """

    n = 2

    def __init__(
        self,
        plant: str = "analytic",
        T: float = 20.0,
        noise_std: float = 1e-3,
        collision: tuple[float, float] | None = None,
    ) -> None:
        self.plant_name, self.T, self.noise_std = plant, float(T), noise_std
        self.collision = collision
        self.dt = 1e-3
        self._windows = CollisionWindows.of(collision, 1, self.dt)  # the loop's blocking windows
        self._spaces(np.full(2, np.inf))
        self.plant: Any = None
        self.goal = np.zeros(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        default = self.np_random.uniform(-np.pi / 2, np.pi / 2, 2)
        self.goal = self._goal_from(options, default)
        noise_seed = int(self.np_random.integers(2**31))
        self.plant = make_plant(self.plant_name, 1, dt=self.dt, noise_std=self.noise_std, seed=noise_seed)
        if hasattr(self.plant, "set_goal"):  # a plant that places obstacles by the goal (MuJoCo's)
            self.plant.set_goal(self.goal[None])
        self.tick = 0
        return self._observation(*self._sense()), self._info(False)

    def _sense(self) -> tuple[np.ndarray, np.ndarray]:
        y_q, y_dq = self.plant.sense()
        return y_q[0], y_dq[0]

    def _blocked(self) -> bool:
        blocked = self._windows.at(self.tick * self.dt)
        return bool(blocked is not None and blocked[0])

    def _info(self, blocked: bool) -> dict:
        q, dq = self.plant.q[0].copy(), self.plant.dq[0].copy()
        return {"q": q, "dq": dq, "goal": self.goal.copy(), "t": self.tick * self.dt, "blocked": blocked}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        u = self._action(action)
        blocked = self._blocked()
        self.plant.step(u[None], np.array([blocked]))
        self.tick += 1
        obs = self._observation(*self._sense())
        truncated = self.tick * self.dt >= self.T - 1e-12
        return obs, self._reward(self.plant.q[0]), False, truncated, self._info(blocked)


class PandaEnv(_JointEnv):
    """The 7-DOF Panda in MuJoCo under torque control at 1 kHz, gravity compensated."""

    n = 7

    def __init__(
        self, model: str = "builtin", T: float = 10.0, noise_q: float = 1e-4, noise_dq: float = 2e-3
    ) -> None:
        self.panda = load_panda(model)
        self.T, self.noise_q, self.noise_dq = float(T), noise_q, noise_dq
        self._spaces(np.asarray(self.panda.torque_limits, dtype=np.float64))
        self.sim: PandaSim | None = None
        self.goal = np.asarray(TRACKING_BASE_POSE, dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.goal = self._goal_from(options, np.asarray(TRACKING_BASE_POSE, dtype=np.float64))
        q0 = np.asarray((options or {}).get("q0", TRACKING_BASE_POSE), dtype=np.float64)
        noise_seed = int(self.np_random.integers(2**31))
        self.sim = PandaSim(self.panda, noise_q=self.noise_q, noise_dq=self.noise_dq, seed=noise_seed)
        self.sim.reset(q0)
        return self._observation(*self.sim.sense()), self._info()

    def _info(self) -> dict:
        sim = self.sim
        assert sim is not None
        return {
            "q": sim.q,
            "dq": sim.dq,
            "goal": self.goal.copy(),
            "t": sim.t,
            "contact_force": sim.contact_force(),
        }

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        self.sim.step(self._action(action))
        obs = self._observation(*self.sim.sense())
        truncated = self.sim.t >= self.T - 1e-12
        return obs, self._reward(self.sim.q), False, truncated, self._info()


def register_environments() -> None:
    """Register ``fgai/Arm2Dof-v0`` and ``fgai/Panda-v0`` with Gymnasium (idempotent)."""
    for env_id, entry in zip(ENV_IDS, ("Arm2DofEnv", "PandaEnv")):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"factorgraph_ai.sims.envs:{entry}")
