"""Classical baselines for the Panda experiments, with the active-inference controllers' interface.

Both act on the raw sensor readings (no state estimation), so their "beliefs" are the readings:
``mu = y_q``, ``mu_p = y_dq``, and ``free_energy = spe = nan``.

- :class:`PID`: the u-AIC's control law f* = Kp (q_g - q) + Kd (q_g' - q') + Ki I with the
  paper's Panda gains as defaults, applied to y instead of the beliefs. I is a plain per-tick
  sum of (q_g - y_q) (no dt), clamped to +-200 per joint (only the integral is saturated).
- :class:`Impedance`: joint impedance tau = K (q_g - q) + D (q_g' - q'), by default with the
  stiffness and damping found in public Franka ROS 2 joint-impedance controller configurations
  (K = 600, 600, 600, 600, 250, 150, 50 N m/rad; D = 30, 30, 30, 30, 10, 10, 5 N m s/rad):
  much stiffer than the paper's u-AIC gains.
- :class:`ZeroTorque`: commands nothing (the gravity-compensated arm floats); a yardstick.

All accept a goal velocity; with ``goal_velocity=None`` they use 0.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai import ModelError
from factorgraph_ai.values import finite_array

from ._state import ViewState

__all__ = ["PID", "Impedance", "ZeroTorque", "PAPER_KP", "PAPER_KD", "PAPER_KI"]

#: The u-AIC's PID gains on the real Panda: config/config_iros_tracking.yaml of
#: cpezzato/unbiased_aic (commit 4962fab), the file launch/unbiased_aic.launch loads: k_p0..k_p6 =
#: 55, 35, 35, 15, 15, 4, 10 (config/uAIC_tuning.yaml, not loaded by the launch file, has 12 and 2
#: on joints 6 and 7); Kd 30 but joint 6 = 10 and Ki 0.01 are set in src/classes/uAIC.cpp.
PAPER_KP = np.array([55.0, 35.0, 35.0, 15.0, 15.0, 4.0, 10.0])
PAPER_KD = np.array([30.0, 30.0, 30.0, 30.0, 30.0, 10.0, 30.0])
PAPER_KI = 0.01
FRANKA_K = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
FRANKA_D = np.array([30.0, 30.0, 30.0, 30.0, 10.0, 10.0, 5.0])


def _gain(value: ArrayLike, name: str, owner: str, n: int) -> np.ndarray:
    """A gain as [n] finite numbers >= 0 (one number, or one per joint), or a ModelError naming it:
    a negative stiffness or gain pushes the arm away from its goal."""
    arr = finite_array(value, f"{owner}: {name}")
    try:
        out = np.broadcast_to(arr, (n,)).copy()
    except ValueError:
        raise ModelError(
            f"{owner}: {name} has shape {arr.shape}; give one number or one per joint ({n})"
        ) from None
    if np.any(out < 0):
        raise ModelError(f"{owner}: {name} = {arr.tolist()} has a negative entry; give values >= 0")
    return out


class _RawSensorController(ViewState):
    """Shared bookkeeping: beliefs are the last readings. A value: copy.copy is a deep copy."""

    uses_velocity_reference = True

    def __init__(self, n: int) -> None:
        self.n = n
        self.mu = np.zeros(n)
        self.mu_p = np.zeros(n)
        self.free_energy = float("nan")
        self.spe = float("nan")
        self._zero = np.zeros(n)

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> None:
        self.mu = np.array(q0, float)
        self.mu_p = np.zeros_like(self.mu) if dq0 is None else np.array(dq0, float)


class PID(_RawSensorController):
    """u = Kp (q_g - y_q) + Kd (q_g' - y_dq) + Ki I, I += (q_g - y_q) each tick, |I| <= i_clamp."""

    def __init__(
        self,
        kp: ArrayLike = PAPER_KP,
        kd: ArrayLike = PAPER_KD,
        ki: ArrayLike = PAPER_KI,
        i_clamp: ArrayLike = 200.0,
        n: int = 7,
    ) -> None:
        super().__init__(n)
        self.kp, self.kd = _gain(kp, "kp", "PID", n), _gain(kd, "kd", "PID", n)
        self.ki, self.i_clamp = _gain(ki, "ki", "PID", n), _gain(i_clamp, "i_clamp", "PID", n)
        self._neg_clamp = -self.i_clamp
        self.integral = np.zeros(n)

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> None:
        super().reset(q0, dq0)
        self.integral = np.zeros(np.shape(q0))

    def step(
        self, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None = None
    ) -> np.ndarray:
        self.mu = y_q
        self.mu_p = y_dq
        e = goal - y_q
        ev = (self._zero if goal_velocity is None else goal_velocity) - y_dq
        integral = self.integral + e
        np.minimum(np.maximum(integral, self._neg_clamp, out=integral), self.i_clamp, out=integral)
        self.integral = integral
        return self.kp * e + self.kd * ev + self.ki * integral


class Impedance(_RawSensorController):
    """tau = K (q_g - y_q) + D (q_g' - y_dq)."""

    def __init__(self, stiffness: ArrayLike = FRANKA_K, damping: ArrayLike = FRANKA_D, n: int = 7) -> None:
        super().__init__(n)
        self.stiffness = _gain(stiffness, "stiffness", "Impedance", n)
        self.damping = _gain(damping, "damping", "Impedance", n)

    def step(
        self, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None = None
    ) -> np.ndarray:
        self.mu = y_q
        self.mu_p = y_dq
        ev = (self._zero if goal_velocity is None else goal_velocity) - y_dq
        return self.stiffness * (goal - y_q) + self.damping * ev


class ZeroTorque(_RawSensorController):
    """Commands zero torque; beliefs are the readings."""

    def __init__(self, n: int = 7) -> None:
        super().__init__(n)

    def step(
        self, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None = None
    ) -> np.ndarray:
        self.mu = y_q
        self.mu_p = y_dq
        return self._zero
