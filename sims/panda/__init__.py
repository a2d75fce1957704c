"""The Franka Emika Panda in MuJoCo, torque controlled at 1 kHz, and the paper's experiments on it.

- ``model``: :func:`load_panda` (built-in MJCF, a local file or Menagerie) and its constants.
- ``sim``: :class:`PandaSim`, the simulator; ``run``: the run loop and :class:`Experiment`.
- ``experiments``: tracking, interaction and collision, with their metrics.
- ``controllers``: registry controllers tuned for the Panda and the inverse-dynamics feed-forward.
- ``compare``: every controller on tracking and interaction.
- ``figures``, ``video``, ``report``: what ``fgai reproduce`` shows of the Panda; ``cli``: ``fgai panda``.
"""

from __future__ import annotations

from .compare import COMPARE_COLUMNS, COMPARE_UNITS, COMPARED, compare, compare_table, format_compare
from .controllers import inverse_dynamics_feedforward, panda_controller
from .experiments import (
    collision,
    collision_experiment,
    collision_metrics,
    interaction,
    interaction_experiment,
    interaction_metrics,
    tracking,
    tracking_experiment,
    tracking_metrics,
)
from .model import (
    BUILTIN_XML,
    CONTROL_DT,
    JOINT_RANGES,
    TORQUE_LIMITS,
    TRACKING_BASE_POSE,
    PandaModel,
    PandaModelError,
    load_panda,
)
from .run import Experiment, run
from .sim import PandaSim

__all__ = [
    "BUILTIN_XML",
    "CONTROL_DT",
    "JOINT_RANGES",
    "TORQUE_LIMITS",
    "TRACKING_BASE_POSE",
    "PandaModel",
    "PandaModelError",
    "load_panda",
    "PandaSim",
    "Experiment",
    "run",
    "tracking",
    "tracking_experiment",
    "tracking_metrics",
    "interaction",
    "interaction_experiment",
    "interaction_metrics",
    "collision",
    "collision_experiment",
    "collision_metrics",
    "compare",
    "format_compare",
    "COMPARED",
    "COMPARE_COLUMNS",
    "COMPARE_UNITS",
    "compare_table",
    "panda_controller",
    "inverse_dynamics_feedforward",
]
