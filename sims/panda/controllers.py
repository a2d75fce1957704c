"""Registry controllers on the Panda, and the inverse-dynamics feed-forward f_ol of ``uaic-ff``."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from factorgraph_ai.models import CONTROLLERS, JointDynamics, make_controller

from ..run_scope import settings_under
from .model import CONTROL_DT, TRACKING_BASE_POSE, load_panda

__all__ = [
    "FEEDFORWARD_SOURCES",
    "InverseDynamicsFeedforward",
    "inverse_dynamics_feedforward",
    "panda_controller",
    "panda_dynamics",
]


#: Where the feed-forward reads the state: the reference (q_ref, q_ref') or the belief mu_x.
FEEDFORWARD_SOURCES = ("reference", "belief")


class InverseDynamicsFeedforward:
    """f_ol: the torque on top of gravity that ``mj_inverse`` gives for the reference's motion.

    The u-AIC calls ``f_ol(mu, mu_p, goal, goal_velocity)`` once per tick. The position and
    velocity are the reference's (``source="reference"``) or the belief mu_x, as the paper
    writes f_ol(mu_x) (``source="belief"``). The acceleration q_ref'' is derived from the
    reference itself, for any reference: the backward difference of the goal velocity over
    one tick (0 on a run's first tick, and when no velocity reference is given). ``reset()``
    (called by the u-AIC's reset) forgets the last tick. ``scale`` multiplies the torque.
    """

    def __init__(
        self,
        model: str | os.PathLike = "builtin",
        source: str = "reference",
        scale: float = 1.0,
        dt: float = CONTROL_DT,
    ) -> None:
        if source not in FEEDFORWARD_SOURCES:
            raise ValueError(f"source must be one of {FEEDFORWARD_SOURCES}, got {source!r}")
        self.model = load_panda(model).model
        self.data = mujoco.MjData(self.model)
        self.source, self.scale, self.dt = source, float(scale), float(dt)
        self._last_velocity: np.ndarray | None = None

    def reset(self) -> None:
        self._last_velocity = None

    def acceleration(self, goal_velocity: np.ndarray | None) -> np.ndarray:
        """q_ref'' of this tick from the goal velocity of this tick and of the last."""
        if goal_velocity is None:
            return np.zeros(7)
        velocity = np.array(goal_velocity, float)
        last, self._last_velocity = self._last_velocity, velocity
        return np.zeros(7) if last is None else (velocity - last) / self.dt

    def __call__(
        self, mu: np.ndarray, mu_p: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None
    ) -> np.ndarray:
        data = self.data
        data.qacc[:7] = self.acceleration(goal_velocity)
        if self.source == "belief":
            data.qpos[:7], data.qvel[:7] = mu, mu_p
        else:
            data.qpos[:7] = goal
            data.qvel[:7] = 0.0 if goal_velocity is None else goal_velocity
        mujoco.mj_inverse(self.model, data)
        # qfrc_inverse already leaves out gravity: gravcomp sits in the passive forces that
        # mj_inverse subtracts, so what is left is inertia, Coriolis and joint damping
        return self.scale * data.qfrc_inverse[:7].copy()


def inverse_dynamics_feedforward(
    model: str | os.PathLike = "builtin", source: str = "reference", scale: float = 1.0
) -> InverseDynamicsFeedforward:
    """The inverse-dynamics f_ol of ``uaic-ff`` (see :class:`InverseDynamicsFeedforward`)."""
    return InverseDynamicsFeedforward(model, source, scale)


def panda_dynamics(
    model: str | os.PathLike = "builtin", pose: Sequence[float] | np.ndarray = TRACKING_BASE_POSE
) -> JointDynamics:
    """The arm's joint-space inertia (armature included) and joint damping at ``pose``: the
    linearisation the horizon u-AIC plans with (gravity is compensated by the model)."""
    panda = load_panda(model)
    data = mujoco.MjData(panda.model)
    data.qpos[panda.qpos_adr] = np.asarray(pose, float)
    mujoco.mj_forward(panda.model, data)
    full = np.zeros((panda.model.nv, panda.model.nv))
    mujoco.mj_fullM(panda.model, data, full)
    dofs = panda.dof_adr
    return JointDynamics(full[np.ix_(dofs, dofs)], panda.model.dof_damping[dofs].copy())


def panda_controller(
    name: str,
    *,
    model: str | os.PathLike = "builtin",
    **options: Any,
) -> Any:
    """The registry's controller ``name`` with its Panda tuning.

    A controller that needs a feed-forward (``uaic-ff``) gets the inverse-dynamics torque of
    the reference on ``model``, at sigma_ol = sigma_u (the registry's entry), unless
    ``feedforward=(f_ol, sigma_ol)`` is given (it derives the reference's motion itself, so it
    needs no list of the moving joints). Inside a :func:`~factorgraph_ai.sims.run_scope.run_scope`
    (a command's --set / --config) the scope's settings for ``name`` go under ``options``."""
    options = settings_under(name, options)
    entry = CONTROLLERS.get(name)
    if entry is not None and "feedforward" in entry.requires and options.get("feedforward") is None:
        options["feedforward"] = (inverse_dynamics_feedforward(model=model), 1.0)
    if entry is not None and "dynamics" in entry.requires and options.get("dynamics") is None:
        options["dynamics"] = panda_dynamics(model)
    return make_controller(name, "panda", **options)
