"""The controller interface every simulation drives, as a :class:`typing.Protocol`.

Anything with these members runs in ``simulate`` (2-DOF), the Panda's ``run``, the
Gymnasium environments' loops and the comparisons, beside the built-in AIC, u-AIC and
baselines: a user's own agent needs no base class.

>>> from factorgraph_ai.models import UAIC, ControllerProtocol
>>> isinstance(UAIC(preset="paper-2dof").reset([0.0, 0.0]), ControllerProtocol)
True
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["ControllerProtocol"]


@runtime_checkable
class ControllerProtocol(Protocol):
    """One tick in, one torque out.

    - ``reset(q0, dq0=None)`` starts the beliefs at a state (shape [n] or [B, n]).
    - ``step(y_q, y_dq, goal, goal_velocity=None)`` takes this tick's readings and goal and
      returns the torque (same shape as ``y_q``). A controller with
      ``uses_velocity_reference = False`` is given ``goal_velocity=None``.
    - ``mu``, ``mu_p``: the beliefs about position and velocity (the readings, for
      controllers without state estimation).
    - ``free_energy``, ``spe``: this tick's free energy and sensory prediction error (NaN for
      controllers that have none).
    """

    uses_velocity_reference: bool

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> Any: ...

    def step(
        self, y_q: np.ndarray, y_dq: np.ndarray, goal: ArrayLike, goal_velocity: ArrayLike | None = None
    ) -> np.ndarray: ...

    @property
    def mu(self) -> np.ndarray: ...

    @property
    def mu_p(self) -> np.ndarray: ...

    @property
    def free_energy(self) -> Any: ...

    @property
    def spe(self) -> Any: ...
