"""The tuning spec: which controller, the search space, the metric weights, the scenarios::

plant = "panda"
controller = "uaic"
trials = 12        # proposals evaluated in all
parallel = 2       # proposals asked per round; fixed, so any cluster runs the same search
seed = 0

[space.kappa_mu]   # a registry option: low, high, log = true for a log-uniform search
low = 20.0
high = 120.0
log = true
[space.Kp]
low = 0.5
high = 2.0
scale = "preset"   # the value multiplies the preset's (per-joint) value

[weights]          # objective = sum of weight x metric, each metric averaged over the scenarios
tracking_rmse = 100.0
rms_jerk = 1e-3

[[scenario]]       # a sweep spec without plant and controllers (trials, duration, tables ...)
experiment = "tracking"
trials = 1
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from factorgraph_ai.checks import count, number, truth

from ..metrics import METRICS
from .outputs import metric_names
from .spec import (
    PLANTS,
    SpecError,
    SweepSpec,
    check_controller,
    check_options,
    positive_int,
    preset_values,
    read_toml,
    sweep_spec,
)

__all__ = ["Param", "TuneSpec", "tune_spec", "load_tune_spec"]

_TOP = ("plant", "controller", "trials", "parallel", "seed", "space", "weights", "scenario", "options")
_PARAM_FIELDS = ("low", "high", "log", "scale")


@dataclass(frozen=True)
class Param:
    """One searched option: uniform (or log-uniform) in [low, high]; ``preset`` is the
    preset's value it multiplies when ``scale = "preset"`` (None: the value is the option)."""

    name: str
    low: float
    high: float
    log: bool = False
    preset: Any = None


@dataclass(frozen=True)
class TuneSpec:
    plant: str
    controller: str
    trials: int
    parallel: int
    seed: int
    space: tuple[Param, ...]
    weights: Mapping[str, float]
    scenarios: tuple[SweepSpec, ...]
    options: Mapping[str, Any]


def _param(controller: str, plant: str, name: str, table: Any) -> Param:
    where = f"[space.{name}]"
    check_options(controller, {name: None}, where)
    if not isinstance(table, Mapping):
        raise SpecError(f"{where} must be a table with low and high")
    unknown = [k for k in table if k not in _PARAM_FIELDS]
    if unknown:
        raise SpecError(f"unknown parameter {unknown[0]!r} in {where}; it takes {', '.join(_PARAM_FIELDS)}")
    low, high = table.get("low"), table.get("high")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high)):
        raise SpecError(f"{where} needs numbers low and high, got low = {low!r}, high = {high!r}")
    low, high = (number(table[k], f"{where} {k}", error=SpecError) for k in ("low", "high"))
    if not low < high:  # type: ignore[operator]
        raise SpecError(f"{where} low = {low} and high = {high} make an empty range: low must be below high")
    log = truth(table.get("log", False), f"{where} log", error=SpecError)
    if log and low <= 0:  # type: ignore[operator]
        raise SpecError(f"{where} log = true needs low > 0, got {low}")
    preset = None
    if "scale" in table:
        if table["scale"] != "preset":
            raise SpecError(f'{where} scale must be "preset" (or left out), got {table["scale"]!r}')
        preset = preset_values(controller, plant).get(name)
        if preset is None:
            raise SpecError(f'{where} scale = "preset": {controller}\'s {plant} preset has no {name}')
    return Param(name, float(low), float(high), log, preset)  # type: ignore[arg-type]


def _weights(data: Mapping[str, Any], scenarios: tuple[SweepSpec, ...]) -> dict[str, float]:
    weights = data.get("weights")
    if not isinstance(weights, Mapping) or not weights:
        raise SpecError("[weights] must name at least one metric and its weight, e.g. tracking_rmse = 1.0")
    produced = {m for s in scenarios for m in metric_names(s)}
    for metric, w in weights.items():
        if metric not in METRICS:
            raise SpecError(f"[weights] unknown metric {metric!r}; the vocabulary has {', '.join(METRICS)}")
        if metric not in produced:
            raise SpecError(
                f"[weights] {metric!r}: no scenario measures it; they give {', '.join(sorted(produced))}"
            )
        number(w, f"[weights] {metric}", 0.0, error=SpecError)
    return {m: float(w) for m, w in weights.items()}


def _scenarios(data: Mapping[str, Any], plant: str, controller: str, seed: int) -> tuple[SweepSpec, ...]:
    tables = data.get("scenario")
    if not isinstance(tables, list) or not tables:
        raise SpecError("[[scenario]] must appear at least once (the set of scenarios the objective runs)")
    out = []
    for i, table in enumerate(tables):
        for key in ("plant", "controllers", "options"):
            if key in table:
                raise SpecError(f"[[scenario]] {i + 1}: {key} belongs at the top of a tuning spec")
        try:
            base = {"trials": 1, "seed": seed}
            spec = sweep_spec({**base, **table, "plant": plant, "controllers": [controller]})
        except SpecError as exc:
            raise SpecError(f"[[scenario]] {i + 1}: {exc}") from None
        out.append(spec)
    return tuple(out)


def tune_spec(data: Mapping[str, Any]) -> TuneSpec:
    """Check a tuning spec given as tables (a parsed TOML file) and return it."""
    unknown = [k for k in data if k not in _TOP]
    if unknown:
        raise SpecError(f"unknown parameter {unknown[0]!r}; a tuning spec has {', '.join(_TOP)}")
    plant = data.get("plant")
    if plant not in PLANTS:
        raise SpecError(f"plant must be one of {', '.join(PLANTS)}, got {plant!r}")
    controller = check_controller(data.get("controller"), plant, "controller")
    space = data.get("space")
    if not isinstance(space, Mapping) or not space:
        raise SpecError("[space] must name at least one registry option to search, e.g. [space.kappa_mu]")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise SpecError(f"seed must be a whole number >= 0, got {seed!r}")
    seed = count(seed, "seed", 0, 2**32 - 1, error=SpecError)
    scenarios = _scenarios(data, plant, controller, seed)
    return TuneSpec(
        plant=plant,
        controller=controller,
        trials=positive_int(data, "trials"),
        parallel=positive_int(data, "parallel", 2),
        seed=seed,
        space=tuple(_param(controller, plant, name, table) for name, table in space.items()),
        weights=_weights(data, scenarios),
        scenarios=scenarios,
        options=check_options(controller, data.get("options", {}), "[options]", plant),
    )


def load_tune_spec(path: str | os.PathLike) -> TuneSpec:
    """Read and check a tuning spec file; a :class:`SpecError` names the file and the field."""
    try:
        return tune_spec(read_toml(path))
    except SpecError as exc:
        raise SpecError(f"{path}: {exc}") from None
