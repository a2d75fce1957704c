"""The one controller registry: a name, a one-line description, a factory and a preset per plant.

Every command, the report, the sweeps and the benchmarks build controllers through
:func:`make_controller`, so adding a controller means adding one :class:`ControllerEntry`
to :data:`CONTROLLERS`.

>>> from factorgraph_ai.models import make_controller
>>> uaic = make_controller("uaic", plant="arm2dof", variant="paper")
>>> uaic.n
2
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from factorgraph_ai import ModelError

from .aic import AIC
from .baselines import PID, Impedance, ZeroTorque
from .uaic import UAIC

__all__ = ["ControllerEntry", "CONTROLLERS", "PLANTS", "make_controller", "controller_names"]

#: The plants the registry knows presets for.
PLANTS = ("arm2dof", "panda")


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of the registry.

    ``factory(**keywords)`` builds it; ``presets`` maps a plant to the preset name passed as
    ``preset=`` (a plant mapped to ``None`` takes the factory's defaults); ``fixed`` are
    keywords this entry always passes (``smoothing=1.0`` for ``uaic-smooth``); ``requires``
    names keywords the caller must give (``feedforward`` for ``uaic-ff``).
    """

    name: str
    title: str
    description: str
    factory: Callable[..., Any]
    presets: Mapping[str, str | None]
    fixed: Mapping[str, Any] = field(default_factory=dict)
    requires: tuple[str, ...] = ()

    def option_names(self) -> tuple[str, ...]:
        """The settings this controller takes as options (its constructor's keywords but the preset)."""
        declared = getattr(self.factory, "option_names", None)
        if callable(declared):  # the paper's controllers: their settings' fields and run options
            return tuple(declared())
        params = inspect.signature(self.factory).parameters
        return tuple(name for name in params if name not in ("self", "preset"))

    def check_options(self, options: Mapping[str, Any]) -> None:
        """A ModelError naming an option the controller does not take, with the ones it does."""
        known = self.option_names()
        unknown = [key for key in options if key not in known]
        if unknown:
            raise ModelError(
                f"controller '{self.name}' has no setting {', '.join(map(repr, unknown))}; "
                f"its settings are: {', '.join(known)}"
            )

    def build(self, plant: str, **options: Any) -> Any:
        if plant not in self.presets:
            raise ModelError(
                f"controller '{self.name}' has no tuning for plant '{plant}'; "
                f"it runs on {', '.join(self.presets)}"
            )
        missing = [key for key in self.requires if options.get(key) is None]
        if missing:
            raise ModelError(f"controller '{self.name}' needs {', '.join(missing)}=...: {self.description}")
        self.check_options(options)
        keywords = dict(self.fixed, **options)
        if self.presets[plant] is not None:
            keywords["preset"] = self.presets[plant]
        try:
            return self.factory(**keywords)
        except TypeError as exc:  # an option the controller does not take
            raise ModelError(f"controller '{self.name}' does not take these options: {exc}") from None


_PAPER = {"arm2dof": "paper-2dof", "panda": "paper-panda"}

_ENTRIES = (
    ControllerEntry("aic", "AIC", "the active inference controller (goal prior on the state)", AIC, _PAPER),
    ControllerEntry("uaic", "u-AIC", "the unbiased AIC (prediction prior, the goal in p(u|x))", UAIC, _PAPER),
    ControllerEntry(
        "uaic-ff",
        "u-AIC + feed-forward",
        "the u-AIC with a feed-forward prior f_ol (sigma_ol = sigma_u); give feedforward=(f_ol, sigma_ol)",
        UAIC,
        {"panda": "paper-panda"},
        requires=("feedforward",),
    ),
    ControllerEntry(
        "uaic-smooth",
        "u-AIC + smoothing",
        "the u-AIC with a smoothing prior (variance 1)",
        UAIC,
        _PAPER,
        fixed=MappingProxyType({"smoothing": 1.0}),
    ),
    ControllerEntry(
        "uaic-cc",
        "u-AIC + control cost",
        "the u-AIC with a control-cost prior (variance 1)",
        UAIC,
        _PAPER,
        fixed=MappingProxyType({"control_cost": 1.0}),
    ),
    ControllerEntry(
        "pid", "PID", "the u-AIC's PID law on the raw sensors (paper's Panda gains)", PID, {"panda": None}
    ),
    ControllerEntry(
        "impedance",
        "impedance",
        "joint impedance with Franka's ROS 2 stiffness and damping",
        Impedance,
        {"panda": None},
    ),
    ControllerEntry(
        "zero",
        "zero torque",
        "commands nothing (the gravity-compensated arm floats)",
        ZeroTorque,
        {"panda": None},
    ),
)

#: name -> entry, in the order the tables list them.
CONTROLLERS: Mapping[str, ControllerEntry] = MappingProxyType({entry.name: entry for entry in _ENTRIES})


def controller_names(plant: str | None = None) -> tuple[str, ...]:
    """The registered names, or those with a tuning for ``plant``."""
    if plant is not None and plant not in PLANTS:
        raise ModelError(f"unknown plant '{plant}'; choose from {', '.join(PLANTS)}")
    return tuple(name for name, entry in CONTROLLERS.items() if plant is None or plant in entry.presets)


def make_controller(name: str, plant: str = "panda", **options: Any) -> Any:
    """A controller by registry name with its preset for ``plant``; ``options`` override the preset
    (any keyword of the controller's constructor, e.g. ``variant="paper"``, ``kappa_mu=100``)."""
    if name not in CONTROLLERS:
        raise ModelError(f"unknown controller '{name}'; choose from {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name].build(plant, **options)
