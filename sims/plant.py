"""The Plant interface every robot of the experiments implements, and plants by name.

A plant is what the one closed loop (:mod:`factorgraph_ai.sims.loop`) drives: it is read by
its sensors, stepped by a torque, and says where it is, what it touches and whether it is
healthy. The analytic 2-DOF arm (:class:`~factorgraph_ai.sims.arm2dof.Arm2Dof`), the MuJoCo
arm (:class:`~factorgraph_ai.sims.arm2dof.MujocoArm2Dof`) and the Panda
(:class:`~factorgraph_ai.sims.panda.PandaSim`) implement it; each keeps its fast path (numba
kernels over a batch of trials, ``mj_step`` with its substeps) behind its own methods.

A plant whose state lives in MuJoCo's memory may also offer :meth:`port`: views of its
joint positions, velocities and controls and one call that advances one control period of
physics. The loop then reads and writes those views directly instead of calling
:meth:`Plant.sense` and :meth:`Plant.step` (the same arithmetic without the per-tick copies).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai import ModelError

__all__ = ["Plant", "MujocoPort", "PlantRegistry"]


@runtime_checkable
class Plant(Protocol):
    """What the loop needs of a robot.

    ``batch`` is the number of trials stepped side by side (their arrays are [B, n]), or
    None for a single robot (arrays [n]); ``dt`` the control period (s).
    """

    batch: int | None
    dt: float

    @property
    def q(self) -> np.ndarray:
        """Joint positions now, [B, n] (or [n])."""

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities now, [B, n] (or [n])."""

    @property
    def time(self) -> float:
        """Simulated seconds since the last reset (control periods stepped times dt)."""

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """This tick's sensor readings (y_q, y_dq), new arrays shaped as ``q``."""

    def step(self, u: ArrayLike, blocked: ArrayLike | None = None) -> Any:
        """Apply the torque ``u`` now for one control period; ``blocked`` (bool [B] or None)
        holds the trials that meet an obstacle during this step (a plant without collisions
        of its own refuses a blocked trial)."""

    def contacts(self) -> np.ndarray:
        """Active contacts after the last step: a count per trial [B] (or one count)."""

    def check_health(self) -> None:
        """Raise :class:`~factorgraph_ai.sims.mujoco_health.SimulationError` when the state is no
        longer finite or the physics engine counted an instability."""


@dataclass(frozen=True)
class MujocoPort:
    """A MuJoCo plant's fast path for the loop: ``qpos``, ``qvel``, ``ctrl`` are views [n] of
    the joint addresses in MuJoCo's memory (valid until the plant is rebuilt), ``advance()``
    steps one control period (``mj_step`` with the model's substeps) with the controls written."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    advance: Callable[[], None]
    #: for the loop's compiled path (sims/_control_callback.py): the model and its data, the
    #: joints' qpos, dof and actuator indices [n] each, and the physics steps per control period
    #: (None: a port without them ticks in Python)
    model: Any = None
    data: Any = None
    addresses: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    substeps: int = 1


class PlantRegistry:
    """Plants of one robot by name: ``register(name, factory)``, ``make(name, batch, **options)``.

    The factory takes ``(batch, **options)`` and returns a :class:`Plant`; an unknown name is a
    :class:`~factorgraph_ai.ModelError` that lists the known ones.
    """

    def __init__(self, robot: str) -> None:
        self.robot = robot
        self._factories: dict[str, Callable[..., Any]] = {}

    def register(self, name: str, factory: Callable[..., Any]) -> None:
        """Add ``factory(batch, **options) -> Plant`` under ``name`` (a name is taken once)."""
        if name in self._factories:
            raise ModelError(f"a {self.robot} plant named {name!r} is already registered")
        self._factories[name] = factory

    def names(self) -> tuple[str, ...]:
        return tuple(self._factories)

    def make(self, name: str, batch: int, **options: Any) -> Plant:
        factory = self._factories.get(name) if isinstance(name, str) else None
        if factory is None:
            raise ModelError(f"plant must be one of {self.names()} or a plant object, got {name!r}")
        return factory(batch, **options)
