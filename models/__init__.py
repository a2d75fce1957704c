"""The paper's generative models, declared with the toolkit, and the controllers that run them.

- ``AIC``: the active inference controller (goal prior on the state, chain-rule action).
- ``UAIC``: the unbiased AIC (prediction prior on the state, the goal in p(u|x)), with the
  optional feed-forward, control-cost and smoothing priors, in the paper's or the authors'
  MATLAB variant.
- ``PID``, ``Impedance``, ``ZeroTorque``: classical baselines on the raw sensors.
- ``Sensor``: an extra sensor p(y_s | q) for the AIC and the u-AIC (``sensors=[...]``).
- ``CONTROLLERS`` / ``make_controller``: the one registry every command builds controllers from.
"""

from ._tick import TickProgram
from ._tick_kernel import TICK as TICK_KERNEL  # the compiled one-row tick (None: numpy)
from .aic import AIC, aic_graph
from .baselines import PID, Impedance, ZeroTorque
from .blocks import block_diagram, blocks_to_dot, draw_blocks
from .multisensor import ENCODER
from .presets import PRESETS, load_preset
from .protocol import ControllerProtocol
from .registry import CONTROLLERS, PLANTS, ControllerEntry, controller_names, make_controller
from .sensors import ObservabilityError, Sensor, SensorBank, SensorError
from .uaic import PREDICTIONS, UAIC, uaic_graph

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
    "CONTROLLERS",
    "PLANTS",
    "ControllerEntry",
    "controller_names",
    "make_controller",
    "block_diagram",
    "blocks_to_dot",
    "draw_blocks",
    "Sensor",
    "SensorBank",
    "SensorError",
    "ObservabilityError",
    "ENCODER",
]
