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

import functools
import importlib
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from factorgraph_ai import ModelError

from .aic import AIC
from .baselines import PID, Impedance, ZeroTorque
from .horizon import uaic_horizon
from .protocol import ControllerProtocol
from .uaic import UAIC

__all__ = [
    "ControllerEntry",
    "CONTROLLERS",
    "PLANTS",
    "make_controller",
    "controller_names",
    "register_controller",
    "resolve_controller",
]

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
        try:
            params = inspect.signature(self.factory).parameters
        except (TypeError, ValueError):  # a builtin without a signature: its options are unknown
            raise ModelError(
                f"controller '{self.name}': cannot read the options of {self.factory!r} (no signature); "
                "give a Python function or class as the factory"
            ) from None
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
        "uaic-horizon",
        "u-AIC + horizon",
        "the u-AIC planning H=20 actions 10 ms apart through the plant's linearised dynamics "
        "(docs/horizon.md); give dynamics=JointDynamics(...) (the Panda's is filled in)",
        uaic_horizon,
        _PAPER,
        requires=("dynamics",),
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

_REGISTRY: dict[str, ControllerEntry] = {entry.name: entry for entry in _ENTRIES}
#: name -> entry, in the order the tables list them (a read-only view: register_controller adds)
CONTROLLERS: Mapping[str, ControllerEntry] = MappingProxyType(_REGISTRY)


def register_controller(
    name: str,
    factory: Callable[..., Any],
    presets: Mapping[str, str | None] | None = None,
    title: str | None = None,
    description: str = "a registered controller",
    replace: bool = False,
) -> ControllerEntry:
    """Add ``factory`` to the registry under ``name``, so every command builds it by name.

    ``presets`` maps each plant it runs on to the preset passed as ``preset=`` (None: the
    factory's defaults; default: every plant, no preset). A taken name is refused unless
    ``replace=True`` (the built-in names never are replaced)."""
    if not isinstance(name, str) or not name or not callable(factory):
        raise ModelError(
            f"register_controller needs a name and a callable factory, got {name!r}, {factory!r}"
        )
    if name in _REGISTRY and (not replace or name in _BUILT_IN):
        raise ModelError(f"controller '{name}' is registered already; choose another name")
    if presets is not None and not isinstance(presets, Mapping):
        raise ModelError(
            f"register_controller('{name}'): presets must be a dict plant -> preset name (or None), "
            f"e.g. {{'panda': None}}; got {presets!r}"
        )
    plants = dict.fromkeys(PLANTS) if presets is None else dict(presets)
    unknown = [p for p in plants if p not in PLANTS]
    if unknown:
        raise ModelError(
            f"register_controller('{name}'): unknown plant(s) {unknown}; plants: {', '.join(PLANTS)}"
        )
    entry = ControllerEntry(
        name, title or name, description, _checked(name, factory), MappingProxyType(plants)
    )
    _REGISTRY[name] = entry
    return entry


#: what a ControllerProtocol has (looked up statically: the beliefs exist only after reset)
_MEMBERS = tuple(m for m in ControllerProtocol.__dict__ if not m.startswith("_")) + (
    "uses_velocity_reference",
)
_ABSENT = object()


def _checked(name: str, factory: Callable[..., Any]) -> Callable[..., Any]:
    """The factory, its result checked to be a ControllerProtocol (its signature kept for the options)."""

    @functools.wraps(factory)
    def build(*args: Any, **kwargs: Any) -> Any:
        controller = factory(*args, **kwargs)
        missing = [m for m in _MEMBERS if inspect.getattr_static(controller, m, _ABSENT) is _ABSENT]
        if missing:
            raise ModelError(
                f"controller '{name}': the factory returned a {type(controller).__name__}, which lacks the "
                f"ControllerProtocol's {', '.join(missing)}"
            )
        return controller

    return build


_BUILT_IN = frozenset(_REGISTRY)


def resolve_controller(spec: str) -> str:
    """A registered name as it is, or ``module:factory`` (a callable on the Python path, found by
    importlib and getattr; nothing is evaluated from the string) registered under ``spec``."""
    if not isinstance(spec, str):
        raise ModelError(f"a controller is a registry name or 'module:factory', got {spec!r}")
    if spec in _REGISTRY:
        return spec
    module_name, colon, attribute = spec.partition(":")
    if not colon:
        raise ModelError(
            f"unknown controller '{spec}'; choose from {', '.join(_REGISTRY)} or give module:factory"
        )
    if (
        not module_name
        or not attribute
        or not all(p.isidentifier() for p in (module_name + "." + attribute).split("."))
    ):
        raise ModelError(f"--controller {spec!r}: write module:factory, e.g. my_models:make_controller")
    try:
        target: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise ModelError(f"--controller {spec}: cannot import module '{module_name}' ({exc})") from None
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise ModelError(f"--controller {spec}: module '{module_name}' has no '{attribute}'")
        target = getattr(target, part)
    if not callable(target):
        raise ModelError(f"--controller {spec}: '{attribute}' is not callable; give a factory")
    register_controller(spec, target, title=spec, description=f"{attribute} from {module_name}")
    return spec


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
