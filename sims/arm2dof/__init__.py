"""The paper's 2-DOF arm: the plants, the closed loop, the trials, Table I and the collision figure.

- ``plant``: the analytic arm (its dynamics and sensor noise); ``mujoco_plant``: the same arm in MuJoCo.
- ``simulate``: a controller on a batch of arms, tick by tick, and the recorded :class:`Trajectory`.
- ``trials``: the authors' fixed goal and collision draws of Table I.
- ``table1``: Table I and the paper's claims on it; ``figure``: the collision figure.
"""

from __future__ import annotations

from .figure import belief_at, draw_collision_figure, run_figure_case
from .mujoco_plant import MujocoArm2Dof
from .plant import Q0, Arm2Dof, Arm2DofParams, SensorNoise
from .simulate import PLANTS, Trajectory, TrajectoryFileError, make_plant, simulate
from .table1 import format_claims, format_table, run_controller, run_table1, table1_table
from .trials import TrialsFileError, load_trials

__all__ = [
    "Arm2Dof",
    "Arm2DofParams",
    "MujocoArm2Dof",
    "Q0",
    "SensorNoise",
    "PLANTS",
    "Trajectory",
    "TrajectoryFileError",
    "make_plant",
    "simulate",
    "load_trials",
    "TrialsFileError",
    "run_controller",
    "run_table1",
    "table1_table",
    "format_table",
    "format_claims",
    "run_figure_case",
    "belief_at",
    "draw_collision_figure",
]
