"""The paper's two robots as Gymnasium environments: ``fgai/Arm2Dof-v0`` and ``fgai/Panda-v0``.

Both register when :mod:`factorgraph_ai.sims` is imported and Gymnasium is installed
(``pip install 'factorgraph-ai[gym]'``)::

    import gymnasium as gym
    import factorgraph_ai.sims  # registers the environments

    env = gym.make("fgai/Panda-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=0, options={"goal": goal})   # obs = [y_q (7), y_dq (7)]
    obs, reward, terminated, truncated, info = env.step(torque)
    frame = env.render()                                     # [300, 400, 3] uint8

- Observation: the noisy sensor readings ``[q (n), dq (n)]``, as the controllers see them.
- Action: the joint torques [N m] in a bounded Box: the Panda's torque limits (87/12 N m); for
  the 2-DOF arm, which has no limit in the paper, +-:data:`ARM_TORQUE_BOUND` (1000 N m), a bound
  above every torque the paper's Table I controllers command (806 N m at most, the u-AIC's step
  response). A torque outside the Box is clipped into it, as MuJoCo clips to a ctrlrange, and
  ``info["action_clipped"]`` says so.
- Reward: minus the squared position error to the goal, ``-|q - q_goal|^2`` (rad^2).
- ``info`` (the same keys after reset and every step, arrays copied): the true state ``q``,
  ``dq``, the ``goal``, the time ``t``, the contact (the Panda's ``contact_force`` in N, the
  2-DOF arm's ``blocked`` flag of the collision) and ``action_clipped``.
- Episodes never terminate on their own; they are truncated by Gymnasium's ``TimeLimit`` at the
  registered ``max_episode_steps`` (20000 ticks = 20 s for the arm, as in Table I; 10000 = 10 s
  for the Panda); ``gym.make(id, max_episode_steps=N)`` changes it. A torque is applied in the
  step it is given: the one-tick delay of :func:`factorgraph_ai.sims.arm2dof.simulate` is the
  caller's choice.
- ``render_mode``: None, ``"rgb_array"`` (frames for ``gymnasium.wrappers.RecordVideo``) or
  ``"human"`` (a window; needs a display), at ``metadata["render_fps"]`` = 30.

Any :class:`factorgraph_ai.models.ControllerProtocol` drives them:
``u = controller.step(obs[:n], obs[n:], goal)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from factorgraph_ai.values import float_array

from .arm2dof import make_plant
from .arm2dof.plant import Arm2DofParams
from .env_render import (
    RENDER_FPS,
    ArmDrawer,
    HumanWindow,
    PandaDrawer,
    available_render_modes,
    check_render_mode,
)
from .loop import CollisionWindows
from .panda import TRACKING_BASE_POSE, PandaSim, load_panda

__all__ = ["Arm2DofEnv", "PandaEnv", "register_environments", "ENV_IDS", "ARM_TORQUE_BOUND"]

ENV_IDS = ("fgai/Arm2Dof-v0", "fgai/Panda-v0")
#: The 2-DOF arm's action bound [N m per joint] (the paper's arm has no torque limit).
ARM_TORQUE_BOUND = 1000.0
#: Ticks per episode at 1 kHz, given to Gymnasium's TimeLimit at registration.
MAX_EPISODE_STEPS = {"fgai/Arm2Dof-v0": 20_000, "fgai/Panda-v0": 10_000}


class _JointEnv(gym.Env):
    """Shared bookkeeping: goal, observation of noisy readings, bounded actions, reward, frames."""

    metadata = {"render_modes": available_render_modes(), "render_fps": RENDER_FPS}
    n: int
    #: the current frame [height, width, 3]; each robot's env defines it
    _frame: Callable[[], np.ndarray]
    goal: np.ndarray  # the joint goal [n] (rad), set by reset
    action_space: spaces.Box  # bounded torques (set by _spaces)
    _window: HumanWindow  # the "human" render mode's window
    #: the keys reset(options=...) reads
    OPTIONS: tuple[str, ...] = ("goal",)

    def _spaces(self, limits: np.ndarray) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (2 * self.n,), np.float64)
        self.action_space = spaces.Box(-limits, limits, (self.n,), np.float64)

    def _options(self, options: dict | None) -> dict:
        """reset()'s options, checked: a dict with only the keys this env reads (a misspelt key
        would otherwise be ignored without a word)."""
        if options is None:
            return {}
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict like {{'goal': [...]}}, got {type(options).__name__}")
        unknown = sorted(set(options) - set(self.OPTIONS), key=str)
        if unknown:
            raise ValueError(f"options has unknown key(s) {unknown}; this env reads {list(self.OPTIONS)}")
        return options

    def _joints(self, value: Any, what: str, unit: str) -> np.ndarray:
        """``n`` finite numbers (float64), or a ValueError naming ``what``."""
        u = float_array(value, what).astype(np.float64, copy=False)  # text, None, complex refused
        if u.shape != (self.n,) or not np.all(np.isfinite(u)):
            raise ValueError(f"{what} must be {self.n} finite {unit}, got {value!r}")
        return u

    def _goal_from(self, options: dict | None, default: np.ndarray) -> np.ndarray:
        return self._joints(
            self._options(options).get("goal", default), "options['goal']", "joint angles [rad]"
        )

    def _action(self, action: Any) -> np.ndarray:
        u = self._joints(action, "the action", "torques [N m]")
        clipped = np.clip(u, self.action_space.low, self.action_space.high)
        self._clipped = bool(np.any(clipped != u))
        return clipped

    def _observation(self, y_q: np.ndarray, y_dq: np.ndarray) -> np.ndarray:
        return np.concatenate([y_q, y_dq]).astype(np.float64)

    def _reward(self, q: np.ndarray) -> float:
        return -float(np.sum((q - self.goal) ** 2))

    def render(self) -> np.ndarray | None:
        """The current frame [height, width, 3] (``"rgb_array"``), or shown in a window (``"human"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() was called with render_mode=None; pass render_mode='rgb_array'")
            return None
        frame = self._frame()
        if self.render_mode == "human":
            self._window.show(frame)
            return None
        return frame

    def _after_step(self) -> None:
        if self.render_mode == "human":
            self.render()


class Arm2DofEnv(_JointEnv):
    """The paper's 2-DOF arm (analytic or MuJoCo plant), optionally blocked for a while.

    ``collision=(t_c, duration)`` freezes the arm over that window, as in Table I's collision rows.
    """

    n = 2

    def __init__(
        self,
        plant: str = "analytic",
        noise_std: float = 1e-3,
        collision: tuple[float, float] | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.plant_name, self.noise_std = plant, noise_std
        self.collision = collision
        self.render_mode = check_render_mode(render_mode)
        self.dt = 1e-3
        self._windows = CollisionWindows.of(collision, 1, self.dt)  # the loop's blocking windows
        self._spaces(np.full(2, ARM_TORQUE_BOUND))
        self.plant: Any = None
        self.goal = np.zeros(2)
        self.tick, self._clipped = 0, False
        params = Arm2DofParams()
        self._drawer = ArmDrawer(params.L1, params.L2) if render_mode else None
        self._window = HumanWindow()

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        default = self.np_random.uniform(-np.pi / 2, np.pi / 2, 2)
        self.goal = self._goal_from(options, default)
        noise_seed = int(self.np_random.integers(2**31))
        self.plant = make_plant(self.plant_name, 1, dt=self.dt, noise_std=self.noise_std, seed=noise_seed)
        if hasattr(self.plant, "set_goal"):  # a plant that places obstacles by the goal (MuJoCo's)
            self.plant.set_goal(self.goal[None])
        self.tick, self._clipped = 0, False
        self._after_step()
        return self._observation(*self._sense()), self._info(False)

    def _sense(self) -> tuple[np.ndarray, np.ndarray]:
        y_q, y_dq = self.plant.sense()
        return y_q[0], y_dq[0]

    def _blocked(self) -> bool:
        blocked = self._windows.at(self.tick * self.dt)
        return bool(blocked is not None and blocked[0])

    def _info(self, blocked: bool) -> dict:
        q, dq = self.plant.q[0].copy(), self.plant.dq[0].copy()
        t = self.tick * self.dt
        return {
            "q": q,
            "dq": dq,
            "goal": self.goal.copy(),
            "t": t,
            "blocked": blocked,
            "action_clipped": self._clipped,
        }

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.plant is None:
            raise RuntimeError("call reset() before step()")
        u = self._action(action)
        blocked = self._blocked()
        self.plant.step(u[None], np.array([blocked]))
        self.tick += 1
        obs = self._observation(*self._sense())
        self._after_step()
        return obs, self._reward(self.plant.q[0]), False, False, self._info(blocked)

    def _frame(self) -> np.ndarray:
        if self.plant is None:
            raise RuntimeError("call reset() before render()")
        assert self._drawer is not None
        return self._drawer.frame(self.plant.q[0], self.goal, self.tick * self.dt)

    def close(self) -> None:
        self._window.close()


class PandaEnv(_JointEnv):
    """The 7-DOF Panda in MuJoCo under torque control at 1 kHz, gravity compensated."""

    n = 7
    OPTIONS = ("goal", "q0")

    def __init__(
        self,
        model: str = "builtin",
        noise_q: float = 1e-4,
        noise_dq: float = 2e-3,
        render_mode: str | None = None,
        width: int = 400,
        height: int = 300,
    ) -> None:
        self.panda = load_panda(model)
        self.noise_q, self.noise_dq = noise_q, noise_dq
        self.render_mode = check_render_mode(render_mode)
        self._spaces(np.asarray(self.panda.torque_limits, dtype=np.float64))
        self.sim: PandaSim | None = None
        self.goal = np.asarray(TRACKING_BASE_POSE, dtype=np.float64)
        self._clipped = False
        self._drawer = PandaDrawer(width, height)
        self._window = HumanWindow()

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.goal = self._goal_from(options, np.asarray(TRACKING_BASE_POSE, dtype=np.float64))
        q0 = self._joints(
            self._options(options).get("q0", TRACKING_BASE_POSE), "options['q0']", "joint angles [rad]"
        )
        noise_seed = int(self.np_random.integers(2**31))
        self.sim = PandaSim(self.panda, noise_q=self.noise_q, noise_dq=self.noise_dq, seed=noise_seed)
        self.sim.reset(q0)
        self._clipped = False
        self._after_step()
        return self._observation(*self.sim.sense()), self._info()

    def _info(self) -> dict:
        sim = self.sim
        assert sim is not None
        return {
            "q": np.array(sim.q),
            "dq": np.array(sim.dq),
            "goal": self.goal.copy(),
            "t": sim.t,
            "contact_force": sim.contact_force(),
            "action_clipped": self._clipped,
        }

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        self.sim.step(self._action(action))
        obs = self._observation(*self.sim.sense())
        self._after_step()
        return obs, self._reward(self.sim.q), False, False, self._info()

    def _frame(self) -> np.ndarray:
        if self.sim is None:
            raise RuntimeError("call reset() before render()")
        return self._drawer.frame(self.sim)

    def close(self) -> None:
        self._drawer.close()
        self._window.close()


def register_environments() -> None:
    """Register ``fgai/Arm2Dof-v0`` and ``fgai/Panda-v0`` with Gymnasium (idempotent), each with
    its TimeLimit (``max_episode_steps``) so that wrappers and vector envs see the truncation."""
    for env_id, entry in zip(ENV_IDS, ("Arm2DofEnv", "PandaEnv")):
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=f"factorgraph_ai.sims.envs:{entry}",
                max_episode_steps=MAX_EPISODE_STEPS[env_id],
            )
