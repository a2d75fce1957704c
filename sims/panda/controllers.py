"""Registry controllers on the Panda, and the inverse-dynamics feed-forward f_ol of ``uaic-ff``."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np

from factorgraph_ai.models import CONTROLLERS, make_controller

from .model import TRACKING_BASE_POSE, load_panda

__all__ = ["inverse_dynamics_feedforward", "panda_controller"]


def inverse_dynamics_feedforward(
    amplitude: float = 0.3,
    joints: Sequence[int] = (1,),
    model: str | os.PathLike = "builtin",
) -> Callable[..., np.ndarray]:
    """f_ol: the torque on top of gravity that mj_inverse gives for the cos reference.

    The u-AIC calls f_ol(mu, mu_p, goal, goal_velocity); the reference's acceleration is
    recovered from the goal (q_ref'' = -(q_ref - q_base) for 0.3 cos t)."""
    m = load_panda(model).model
    data = mujoco.MjData(m)
    base = np.asarray(TRACKING_BASE_POSE, float)
    moving = np.zeros(7, bool)
    moving[[j - 1 for j in joints]] = True

    def f_ol(
        mu: np.ndarray, mu_p: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None
    ) -> np.ndarray:
        goal = np.asarray(goal, float)
        data.qpos[:7] = goal
        data.qvel[:7] = 0.0 if goal_velocity is None else goal_velocity
        data.qacc[:7] = np.where(moving, -(goal - base), 0.0)
        mujoco.mj_inverse(m, data)
        # qfrc_inverse already leaves out gravity: gravcomp sits in the passive forces that
        # mj_inverse subtracts, so what is left is inertia, Coriolis and joint damping
        return data.qfrc_inverse[:7].copy()

    return f_ol


def panda_controller(
    name: str,
    *,
    model: str | os.PathLike = "builtin",
    joints: Sequence[int] = (1,),
    **options: Any,
) -> Any:
    """The registry's controller ``name`` with its Panda tuning.

    A controller that needs a feed-forward (``uaic-ff``) gets the inverse-dynamics torque of
    the cos reference on ``joints`` of ``model``, at sigma_ol = sigma_u (the registry's entry),
    unless ``feedforward=(f_ol, sigma_ol)`` is given."""
    entry = CONTROLLERS.get(name)
    if entry is not None and "feedforward" in entry.requires and options.get("feedforward") is None:
        options["feedforward"] = (inverse_dynamics_feedforward(joints=joints, model=model), 1.0)
    return make_controller(name, "panda", **options)
