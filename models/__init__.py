"""The paper's generative models, declared with the toolkit, and the controllers that run them.

- ``AIC``: the active inference controller (goal prior on the state, chain-rule action).
- ``UAIC``: the unbiased AIC (prediction prior on the state, the goal in p(u|x)), with the
  optional feed-forward, control-cost and smoothing priors, in the paper's or the authors'
  MATLAB variant.
- ``PID``, ``Impedance``, ``ZeroTorque``: classical baselines on the raw sensors.
- ``Sensor``: an extra sensor p(y_s | q) for the AIC and the u-AIC (``sensors=[...]``).
- ``AICSettings`` / ``UAICSettings``: the settings as frozen dataclasses; ``PRESETS`` holds instances.
- ``GraphController``: any declared graph as a controller, by naming its nodes' roles;
  ``uaic_as_graph`` / ``aic_as_graph`` the paper's two re-declared through it.
- ``uaic_horizon``: the u-AIC with a planning horizon (docs/horizon.md).
- ``CONTROLLERS`` / ``make_controller`` / ``register_controller``: the one registry every
  command builds controllers from.
"""

from ._tick import TickProgram
from ._tick_kernel import TICK as TICK_KERNEL  # the compiled one-row tick (None: numpy)
from .aic import AIC, aic_graph
from .baselines import PID, Impedance, ZeroTorque
from .blocks import block_diagram, blocks_to_dot, draw_blocks
from .graph_controller import GraphController
from .graph_paper import aic_as_graph, uaic_as_graph
from .graph_roles import ActionDescent, ActionMode, Descent, Exact, Integral, RoleError, SensorReflex
from .horizon import JointDynamics, horizon_graph, uaic_horizon
from .horizon_receding import RecedingHorizonUAIC
from .multisensor import ENCODER
from .presets import PRESETS, load_preset, preset_settings
from .protocol import ControllerProtocol
from .registry import (
    CONTROLLERS,
    PLANTS,
    ControllerEntry,
    controller_names,
    make_controller,
    register_controller,
    resolve_controller,
)
from .sensors import ObservabilityError, Sensor, SensorBank, SensorError
from .settings import AICSettings, UAICSettings, setting_names
from .uaic import PREDICTIONS, UAIC, uaic_graph
from .uaic_variants import DEFAULT_PREDICTION, UAICVariant

__all__ = [
    "AIC",
    "UAIC",
    "PREDICTIONS",
    "PID",
    "Impedance",
    "ZeroTorque",
    "ControllerProtocol",
    "TickProgram",
    "TICK_KERNEL",
    "aic_graph",
    "uaic_graph",
    "PRESETS",
    "load_preset",
    "preset_settings",
    "AICSettings",
    "UAICSettings",
    "UAICVariant",
    "DEFAULT_PREDICTION",
    "UAICVariant",
    "setting_names",
    "CONTROLLERS",
    "PLANTS",
    "ControllerEntry",
    "controller_names",
    "make_controller",
    "register_controller",
    "resolve_controller",
    "GraphController",
    "RoleError",
    "Exact",
    "Descent",
    "ActionMode",
    "ActionDescent",
    "SensorReflex",
    "Integral",
    "uaic_as_graph",
    "aic_as_graph",
    "JointDynamics",
    "horizon_graph",
    "uaic_horizon",
    "RecedingHorizonUAIC",
    "block_diagram",
    "blocks_to_dot",
    "draw_blocks",
    "Sensor",
    "SensorBank",
    "SensorError",
    "ObservabilityError",
    "ENCODER",
]
