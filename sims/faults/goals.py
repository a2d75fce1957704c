"""Goal schedules of a fault run: what the controllers are asked to track, tick by tick.

- ``Step()``: the Table I protocol, the goal itself from t = 0 (a step of up to ~3 rad on the
  arm: Kp 250 asks ~750 N m at once). A stress test for the residuals.
- ``Reference(duration)``: a minimum-jerk reference from the start pose to the goal over
  ``duration`` s, q_ref = q0 + (g - q0) s(t / D) with s(x) = 10 x^3 - 15 x^4 + 6 x^5, then the
  goal. The u-AIC is given the reference velocity too (its f* has Kd (mu_g' - mu')), the AIC
  the position only, as in the authors' u-AIC code (mu_d = q + h v_ref).

A schedule is a small strategy object: ``at(t, q0, goal)`` gives (position, velocity), [B, n].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from factorgraph_ai import ModelError

GOALS = ("reference", "step")
#: the reference's default duration (s) per robot: 1 s on the arm, 2 s on the Panda
DEFAULT_DURATION = {"arm": 1.0, "panda": 2.0}


class GoalSchedule(Protocol):
    """What a fault run tracks: ``at(t, q0, goal)`` gives (position, velocity), [B, n]."""

    def at(self, t: float, q0: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class Step:
    """The goal from t = 0, no velocity reference (Table I)."""

    name: str = "step"

    def at(self, t: float, q0: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return goal, np.zeros_like(goal)


@dataclass(frozen=True)
class Reference:
    """A minimum-jerk reference from q0 to the goal over ``duration`` s."""

    duration: float = 1.0
    name: str = "reference"

    def __post_init__(self) -> None:
        if not (isinstance(self.duration, (int, float)) and np.isfinite(self.duration) and self.duration > 0):
            raise ModelError(
                f"the reference's duration must be a positive number of s, got {self.duration!r}"
            )

    def at(self, t: float, q0: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = min(max(t / self.duration, 0.0), 1.0)
        s = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
        ds = 30.0 * x * x * (1.0 - x) ** 2 / self.duration
        span = goal - q0
        return q0 + s * span, ds * span


def make_schedule(goal: str, robot: str = "arm", duration: float | None = None) -> Step | Reference:
    """``"reference"`` (duration: the robot's default) or ``"step"``; a ModelError names the choices."""
    if goal == "step":
        return Step()
    if goal == "reference":
        return Reference(DEFAULT_DURATION[robot] if duration is None else float(duration))
    raise ModelError(f"unknown goal schedule '{goal}'; choose from {', '.join(GOALS)}")
