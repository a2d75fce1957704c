"""Every controller on the Panda's tracking and interaction runs, one row each."""

from __future__ import annotations

import numpy as np

from factorgraph_ai.models import controller_names

from .controllers import panda_controller
from .experiments import interaction, tracking

__all__ = ["compare", "format_compare", "COMPARED"]

#: The controllers compare() runs by default: every registered Panda controller but the zero torque.
COMPARED = tuple(name for name in controller_names("panda") if name != "zero")


def compare(seed: int = 0, controllers=None) -> dict:
    """Tracking and interaction for each controller (default: all); scalars over the moving joints."""
    rows = {}
    for name in COMPARED if controllers is None else controllers:
        _, track = tracking(panda_controller(name), seed=seed)
        traj, inter = interaction(panda_controller(name), seed=seed)
        moving = np.zeros(7, bool)
        moving[0] = True  # tracking moves joint 1
        rows[name] = {
            "tracking_rmse": float(np.mean(track["rmse_after_4s"][moving])),
            "rms_jerk": float(np.mean(track["rms_jerk"][moving])),
            "effort": float(np.mean(np.asarray(traj["u"]) ** 2)),
            "overshoot_rad": float(np.max(inter["overshoot_rad"])),
            "peak_torque": float(np.max(inter["peak_torque_hold"])),
        }
    return {"rows": rows}


def format_compare(result: dict) -> str:
    cols = ("tracking_rmse", "rms_jerk", "effort", "overshoot_rad", "peak_torque")
    lines = [f"{'controller':<13}" + "".join(f"{c:>15}" for c in cols)]
    for name, row in result["rows"].items():
        lines.append(f"{name:<13}" + "".join(f"{row[c]:>15.4g}" for c in cols))
    return "\n".join(lines)
