"""Controller settings from the command line: ``--set KEY=VALUE`` and ``--config FILE``.

``--set Kp=300 --set sigma_u=0.5`` overrides settings of the controller's preset; a value is
read as a TOML value (``300``, ``0.5``, ``[55, 35, 35]``, ``"paper"``, ``true``), a bare word
as a string. ``--set uaic.Kp=300`` addresses one controller of a command that runs several
(``fgai table1`` runs the AIC and the u-AIC). Every key is checked against the controller's
settings before anything runs; an unknown one gets an error that lists the valid ones.
"""

from __future__ import annotations

import argparse
import tomllib
from collections.abc import Iterable, Sequence
from typing import Any

from factorgraph_ai import ModelError
from factorgraph_ai.checks import agrees, number, numbers
from factorgraph_ai.models import CONTROLLERS, controller_names, resolve_controller

__all__ = [
    "parse_settings",
    "settings_for",
    "add_settings_flag",
    "add_controller_flag",
    "PLANT_DT",
    "check_plant_settings",
]

#: each plant's step (s): a controller's ``dt`` must equal it, or it integrates at another rate
PLANT_DT = {"arm2dof": 1e-3, "analytic": 1e-3, "mujoco": 1e-3, "panda": 1e-3}


#: the largest magnitude a setting given by --set, --config or a spec may have: over 1000x the
#: largest value of any preset (the Franka impedance's 600 N m/rad), where a gain on a 1 rad error
#: already commands 1e6 N m; a typo such as Kp=1e300 is refused here, naming the key, rather than
#: run into a torque or a free energy that overflows float64
SETTING_MAX = 1e6


def _bounded(value: Any, where: str, error: type[Exception]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _bounded(item, f"{where} {key}" if where == "--set" else f"{where}.{key}", error)
    elif isinstance(value, (list, tuple)):
        for item in value:
            _bounded(item, where, error)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        number(value, where, -SETTING_MAX, SETTING_MAX, error=error)


def check_plant_settings(options: Any, plant: str, where: str, error: type[Exception] = ValueError) -> None:
    """Settings that must agree with the plant (its step ``dt``), checked against it; every
    number in ``options`` finite and within +-:data:`SETTING_MAX`, the key named when not."""
    numbers(options, where, error=error)
    _bounded(options, where, error)
    if isinstance(options, dict) and "dt" in options and plant in PLANT_DT:
        agrees(options["dt"], f"{where} dt", PLANT_DT[plant], f"the {plant} plant", error=error)


def _value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string setting such as variant=paper


def parse_settings(items: Iterable[str] | None) -> dict[str | None, dict[str, Any]]:
    """``["Kp=300", "uaic.sigma_u=0.5"]`` -> ``{None: {"Kp": 300}, "uaic": {"sigma_u": 0.5}}``
    (None: every controller of the command that has the setting)."""
    out: dict[str | None, dict[str, Any]] = {}
    for item in items or ():
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set {item!r}: write KEY=VALUE, e.g. --set Kp=300 or --set uaic.Kp=300")
        target, _, name = key.strip().rpartition(".")
        value = numbers(_value(text.strip()), f"--set {name}", error=ValueError)
        out.setdefault(target or None, {})[name] = value
    return out


def settings_for(
    parsed: dict[str | None, dict[str, Any]], controllers: Sequence[str], plant: str | None = None
) -> dict[str, dict[str, Any]]:
    """The options of each of ``controllers`` (registry names), every key checked: a key aimed at
    no controller of the command, or taken by none of them, is an error naming the valid ones;
    with ``plant``, settings that must agree with it (``dt``) are checked against it."""
    out: dict[str, dict[str, Any]] = {name: {} for name in controllers}
    for target, settings in parsed.items():
        if target is not None and target not in controllers:
            raise ValueError(f"--set {target}.…: this command runs {', '.join(controllers)}, not {target}")
        for key, value in settings.items():
            scope = [target] if target else list(controllers)
            takers = [c for c in scope if key in _names(c)]
            if not takers:
                valid = sorted({n for c in scope for n in _names(c)})
                raise ValueError(f"--set {key}: no setting of {', '.join(scope)}; valid: {', '.join(valid)}")
            for name in takers:
                out[name][key] = value
    if plant is not None:
        for options in out.values():
            check_plant_settings(options, plant, "--set")
    return out


def _names(controller: str) -> tuple[str, ...]:
    return CONTROLLERS[controller].option_names()


def add_settings_flag(parser: argparse.ArgumentParser) -> None:
    """``--set KEY=VALUE`` (repeatable) on a command that builds controllers."""
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a controller setting, e.g. --set Kp=300 --set sigma_u=0.5 (repeatable)",
    )


class _ControllerChoices:
    """``--controller``'s choices: the registry's names for the plant (listed in the help), and
    any ``module:factory`` (resolved by :func:`_controller_spec` before argparse checks it)."""

    def __init__(self, plant: str) -> None:
        self.plant = plant

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(controller_names(self.plant))

    def __contains__(self, spec: object) -> bool:
        return isinstance(spec, str) and (spec in controller_names(self.plant) or ":" in spec)


def _controller_spec(text: str) -> str:
    """A registered name, or module:factory imported (importlib) and registered under it."""
    try:
        return resolve_controller(text)
    except ModelError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_controller_flag(parser: argparse.ArgumentParser, plant: str, help_default: str = "uaic") -> None:
    """``--controller NAME`` (a registry name) or ``--controller module:factory`` (a factory on the
    Python path returning a ControllerProtocol; nothing is evaluated from the string)."""
    parser.add_argument(
        "--controller",
        type=_controller_spec,
        choices=_ControllerChoices(plant),
        help=f"registry name (default {help_default}) or module:factory, a factory on the Python path",
    )
