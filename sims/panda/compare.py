"""Every controller on the Panda's tracking and interaction runs, one row each."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from factorgraph_ai.models import controller_names

from ..table import Column, Table
from .controllers import panda_controller
from .experiments import interaction, tracking

__all__ = ["compare", "compare_table", "format_compare", "COMPARED", "COMPARE_COLUMNS", "COMPARE_UNITS"]

#: The controllers compare() runs by default: every registered Panda controller but the zero torque.
COMPARED = tuple(name for name in controller_names("panda") if name != "zero")
#: The unit of each metric in a compare() row, in the table's column order.
COMPARE_UNITS = {
    "tracking_rmse": "rad",
    "rms_jerk": "N m/s",
    "effort": "N^2 m^2",
    "overshoot_rad": "rad",
    "peak_torque": "N m",
}
#: The column order of the comparison table (keys of compare()'s rows).
COMPARE_COLUMNS = tuple(COMPARE_UNITS)


def compare(seed: int = 0, controllers: Sequence[str] | None = None) -> dict:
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


def compare_table(result: dict) -> Table:
    """compare()'s rows as one Table: a controller column, then :data:`COMPARE_COLUMNS`."""
    columns = [Column("controller"), *(Column(key, unit=unit) for key, unit in COMPARE_UNITS.items())]
    rows = [{"controller": name, **row} for name, row in result["rows"].items()]
    return Table(columns, rows)


def format_compare(result: dict) -> str:
    """compare()'s result as aligned plain text, one line per controller."""
    return compare_table(result).text()
