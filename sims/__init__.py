"""Robots and experiments driven by the paper's controllers, one sub-package per robot.

- :mod:`factorgraph_ai.sims.arm2dof`: the paper's 2-DOF arm (analytic and MuJoCo plants),
  ``simulate``, the trials, Table I and the collision figure.
- :mod:`factorgraph_ai.sims.panda`: the MuJoCo Franka Panda, its run loop, the paper's three
  experiments, baselines, figures, video and report section.
- :mod:`factorgraph_ai.sims.plant` and :mod:`factorgraph_ai.sims.loop`: the Plant interface the
  robots implement and the one closed loop every experiment, fault run and sweep ticks through.
- :mod:`factorgraph_ai.sims.metrics`: the metrics both robots share, and their vocabulary.
- :mod:`factorgraph_ai.sims.table`: the one table that renders text, markdown and CSV.
- :mod:`factorgraph_ai.sims.reproduce`: ``fgai reproduce``, the whole report.

The most used names are re-exported here: ``from factorgraph_ai.sims import simulate, run_table1``.
"""

from __future__ import annotations

import os
import sys
from importlib.util import find_spec

# Headless machines have no display for MuJoCo's default GLFW backend; EGL renders offscreen.
# MuJoCo picks its GL backend when it is first imported, so this runs before any sub-package
# (each of which imports mujoco) is loaded.
if (
    "mujoco" not in sys.modules
    and not os.environ.get("MUJOCO_GL")
    and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
):
    os.environ["MUJOCO_GL"] = "egl"

from .arm2dof import Arm2Dof, MujocoArm2Dof, Trajectory, run_table1, simulate  # noqa: E402
from .loop import ClosedLoop, Goals, Hooks  # noqa: E402
from .metrics import METRICS, step_response_info, trial_metrics  # noqa: E402
from .panda import PandaSim, collision, compare, interaction, load_panda, run, tracking  # noqa: E402
from .plant import Plant  # noqa: E402
from .table import Table  # noqa: E402

if find_spec("gymnasium") is not None:  # the [gym] extra: fgai/Arm2Dof-v0 and fgai/Panda-v0
    from .envs import register_environments

    register_environments()

__all__ = [
    "Arm2Dof",
    "MujocoArm2Dof",
    "Trajectory",
    "simulate",
    "run_table1",
    "PandaSim",
    "load_panda",
    "run",
    "tracking",
    "interaction",
    "collision",
    "compare",
    "METRICS",
    "step_response_info",
    "trial_metrics",
    "Table",
    "Plant",
    "ClosedLoop",
    "Goals",
    "Hooks",
]
