"""The sweep spec: what a robustness study draws, for which controllers, on which plant.

A spec is a TOML file (or the same tables as a dict, through :func:`sweep_spec`)::

    plant = "arm2dof"              # or "panda"
    controllers = ["aic", "uaic"]  # registry names
    trials = 200                   # per controller
    seed = 0                       # every trial's draws and sensor noise derive from (seed, trial)
    chunk = 100                    # trials per unit of work
    duration = 10.0                # seconds per trial (Panda: default the experiment's length)
    experiment = "collision"       # Panda only: tracking | interaction | collision
    threads = 2                    # Panda only: runs stepped in parallel threads inside a chunk
    format = "csv"                 # or "parquet" (needs pyarrow)

    [goals]        # arm: goal uniform in [low, high] per joint; Panda: offset = 0.1 (rad, +-)
    [initial]      # arm: q0 = hanging down + uniform(-spread, spread) per joint
    [collision]    # probability, start = [lo, hi], duration = [lo, hi] (s)
    [model_error]  # mass, inertia, friction: +-percent, one draw per trial for the whole arm
    [noise]        # scale = [lo, hi]: multiplies the plant's nominal sensor noise
    [options.uaic] # registry options of one controller, e.g. variant = "paper"

A range is ``[low, high]`` (uniform) or one number (fixed). Every error is a
:class:`SpecError` that names the field and says how to fix it.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from factorgraph_ai.checks import count, number
from factorgraph_ai.models import CONTROLLERS

from ..presets import SpecError, check_controller, check_options, read_small_text
from .perturbations import PERTURBATIONS, check_tables

__all__ = [
    "SpecError",
    "SweepSpec",
    "sweep_spec",
    "load_sweep_spec",
    "read_toml",
    "check_controller",
    "check_options",
    "preset_values",
]

PLANTS = ("arm2dof", "panda")
#: the longest trial a spec may ask for (s)
MAX_DURATION = 3600.0
PANDA_EXPERIMENTS = ("tracking", "interaction", "collision")
FORMATS = ("csv", "parquet")
_TOP = ("plant", "controllers", "trials", "seed", "chunk", "duration", "experiment", "threads", "format")


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep spec (see the module docstring); ``tables`` holds the perturbation
    tables by name, ``options`` the registry options per controller."""

    plant: str
    controllers: tuple[str, ...]
    trials: int
    seed: int = 0
    chunk: int = 100
    duration: float | None = None
    experiment: str | None = None
    threads: int = 1
    format: str = "csv"
    tables: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def as_dict(self) -> dict:
        """Plain data (the results folder's manifest: a resumed run must have the same)."""
        out = asdict(self)
        out["controllers"] = list(self.controllers)
        return out


def read_toml(path: str | os.PathLike, what: str = "spec file") -> dict:
    """A TOML file as a dict; a missing, special, oversized, non-UTF-8 or malformed file is a
    :class:`SpecError` naming it and what is wrong."""
    text = read_small_text(path, what, SpecError)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{what} {path} is not valid TOML: {exc}") from None


#: the largest count a spec takes (trials, chunk, threads, parallel): past it the trial ids and
#: the size estimates leave int64, and no run of that size is meant
MAX_COUNT = 10**9


def positive_int(data: Mapping[str, Any], key: str, default: int | None = None) -> int:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise SpecError(f"{key} must be a whole number >= 1, got {value!r}")
    value = count(value, key, 1, error=SpecError)
    if value > MAX_COUNT:
        shown = value if len(str(value)) < 30 else f"a {len(str(value))}-digit number"
        raise SpecError(f"{key} = {shown} is over {MAX_COUNT:.0e}, the largest count a spec takes")
    return value


def _choice(data: Mapping[str, Any], key: str, choices: tuple[str, ...], default: str | None) -> str:
    value = data.get(key, default)
    if value not in choices:
        raise SpecError(f"{key} must be one of {', '.join(choices)}, got {value!r}")
    return str(value)


def _duration(data: Mapping[str, Any], plant: str) -> float | None:
    value = data.get("duration", 10.0 if plant == "arm2dof" else None)
    if value is None and plant == "panda":
        return None  # the experiment's own length
    return number(value, "duration (s)", 0.0, MAX_DURATION, low_open=True, error=SpecError)


def _options(data: Mapping[str, Any], controllers: tuple[str, ...], plant: str) -> dict[str, dict]:
    options = data.get("options", {})
    if not isinstance(options, Mapping):
        raise SpecError("[options] must be a table of tables, e.g. [options.uaic] variant = 'paper'")
    for name, table in options.items():
        if name not in controllers:
            raise SpecError(f"[options.{name}]: {name!r} is not among controllers = {list(controllers)}")
        if not isinstance(table, Mapping):
            raise SpecError(f"[options.{name}] must be a table of registry options")
    return {name: check_options(name, table, f"[options.{name}]", plant) for name, table in options.items()}


def _unknown_top_level(data: Mapping[str, Any]) -> None:
    known = (*_TOP, *PERTURBATIONS, "options")
    unknown = [key for key in data if key not in known]
    if unknown:
        raise SpecError(f"unknown parameter {unknown[0]!r}; a sweep spec has {', '.join(known)}")


def sweep_spec(data: Mapping[str, Any]) -> SweepSpec:
    """Check a sweep spec given as tables (a parsed TOML file) and return it."""
    _unknown_top_level(data)
    plant = _choice(data, "plant", PLANTS, None)
    controllers = data.get("controllers")
    if not isinstance(controllers, list) or not controllers:
        raise SpecError("controllers must be a non-empty list of registry names, e.g. ['aic', 'uaic']")
    names = tuple(check_controller(c, plant, "controllers") for c in controllers)
    twice = sorted({c for c in names if names.count(c) > 1})
    if twice:
        raise SpecError(f"controllers lists {', '.join(map(repr, twice))} more than once; name each once")
    experiment = _choice(data, "experiment", PANDA_EXPERIMENTS, None) if plant == "panda" else None
    if plant == "arm2dof" and "experiment" in data:
        raise SpecError("experiment is for the Panda only; the 2-DOF arm runs reaching trials")
    tables = {name: dict(data[name]) for name in PERTURBATIONS if name in data}
    check_tables(tables, plant, experiment, SpecError)
    return SweepSpec(
        plant=plant,
        controllers=names,
        trials=positive_int(data, "trials"),
        seed=_seed(data),
        chunk=positive_int(data, "chunk", 100),
        duration=_duration(data, plant),
        experiment=experiment,
        threads=positive_int(data, "threads", 1),
        format=_choice(data, "format", FORMATS, "csv"),
        tables=tables,
        options=_options(data, names, plant),
    )


def _seed(data: Mapping[str, Any]) -> int:
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise SpecError(f"seed must be a whole number >= 0, got {seed!r}")
    return count(seed, "seed", 0, 2**32 - 1, error=SpecError)


def load_sweep_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and check a sweep spec file; a :class:`SpecError` names the file and the field."""
    try:
        return sweep_spec(read_toml(path))
    except SpecError as exc:
        raise SpecError(f"{path}: {exc}") from None


def preset_values(controller: str, plant: str) -> dict:
    """The keywords of the controller's preset for ``plant`` (empty when it has none)."""
    from factorgraph_ai.models import PRESETS, load_preset

    entry = CONTROLLERS[controller]
    preset = entry.presets.get(plant)
    family = getattr(entry.factory, "__name__", "")
    if preset is None or family not in PRESETS:
        return {}
    return {**load_preset(family, preset), **entry.fixed}
