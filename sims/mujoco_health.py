"""MuJoCo's own alarms, raised as errors instead of left on stderr.

MuJoCo reports an unstable simulation (NaN, inf or huge accelerations, positions or
velocities, or a bad control) only by a warning on stderr and a counter in
``data.warning``; with its default settings it then resets the state and carries on, so a
run finishes with numbers that mean nothing. The plants read those counters every
CHECK_EVERY ticks (not every tick: the control loop stays fast) and raise
:class:`SimulationError` naming the model and the time. A NaN torque is caught at its own
tick, by the one finiteness check the plants make per step.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from factorgraph_ai import ModelError

__all__ = ["SimulationError", "CHECK_EVERY", "check_warnings", "check_torque"]

#: ticks between reads of MuJoCo's warning counters (0.1 s at 1 kHz)
CHECK_EVERY = 100

_INSTABILITY = {
    mujoco.mjtWarning.mjWARN_BADQPOS: "NaN, inf or huge joint positions",
    mujoco.mjtWarning.mjWARN_BADQVEL: "NaN, inf or huge joint velocities",
    mujoco.mjtWarning.mjWARN_BADQACC: "NaN, inf or huge joint accelerations",
    mujoco.mjtWarning.mjWARN_BADCTRL: "NaN, inf or huge controls",
}


class SimulationError(ModelError):
    """The simulation itself failed: MuJoCo found it unstable, or a torque was NaN or inf."""


def check_warnings(data: mujoco.MjData, model_name: str, t: float) -> None:
    """SimulationError if MuJoCo counted an instability warning in ``data`` up to time ``t``."""
    for kind, words in _INSTABILITY.items():
        stat = data.warning[int(kind)]
        if stat.number:
            raise SimulationError(
                f"MuJoCo found the simulation of {model_name} unstable by t = {t:.3f} s ({words}, "
                f"{stat.number} time(s), first at DOF/actuator {stat.lastinfo}); MuJoCo resets the "
                "state then, so the run is void. Check the model's masses, inertias and timestep, "
                "or the controller's gains"
            )


def check_torque(tau: np.ndarray, model_name: str, t: float) -> None:
    """SimulationError at the tick a torque is NaN or inf (MuJoCo would apply zero instead)."""
    if not math.isfinite(float(np.sum(tau))):
        bad = np.flatnonzero(~np.isfinite(np.ravel(tau)))
        raise SimulationError(
            f"{model_name} at t = {t:.3f} s: the controller's torque is NaN or inf at entry/entries "
            f"{bad.tolist()}; MuJoCo would apply zero torque there instead"
        )
