"""What a sweep varies from trial to trial: one :class:`Perturbation` per table of the spec.

Each perturbation declares its fields, the plants (and Panda experiments) it applies to, the
trial-table columns it draws, and how its draws change a trial's set-up. Trial k of a sweep
with seed s draws perturbation p from its own generator,
``SeedSequence(s, spawn_key=(k, p.stream))``, so a trial's draws depend on neither its chunk
nor the other tables of the spec (and differ from its sensor-noise stream, spawn key (k,)).

Extension point for the faults of the fault-tolerance issue (not landed): a fault is one
more :class:`Perturbation`, added with :func:`register_perturbation` under its table name
(e.g. ``faults``) with a new ``stream`` number. Its ``apply_arm`` / ``apply_panda`` receive
the trial set-ups below; a fault that acts inside the tick (a frozen sensor, a dropped
command) also needs a hook in ``simulate`` / ``panda.run`` that those set-ups can carry.
Until such an entry is registered, a ``[faults]`` table is an unknown parameter.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Perturbation", "PERTURBATIONS", "register_perturbation", "check_tables", "ArmSetup", "PandaSetup"]

#: Table I's goal box (rad), the default goals of an arm sweep.
GOAL_BOX = (-1.57, 1.57)


@dataclass
class ArmSetup:
    """The set-up of one chunk of 2-DOF trials, [B, ...] arrays that the perturbations fill.

    ``mass``, ``inertia``, ``friction`` are per-trial factors on the paper's arm."""

    goal: np.ndarray
    q0: np.ndarray
    collision_start: np.ndarray
    collision_duration: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    friction: np.ndarray
    noise_scale: np.ndarray


@dataclass
class PandaSetup:
    """The set-up of one Panda run: factors on the model, the experiment's keywords, the noise."""

    goal_offset: np.ndarray = field(default_factory=lambda: np.zeros(7))
    mass: float = 1.0
    inertia: float = 1.0
    damping: float = 1.0
    noise_scale: float = 1.0
    experiment: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Perturbation:
    """One spec table: ``fields`` (name -> meaning), where it applies, the draw of one trial
    (``draw(table, rng, plant) -> {column: value}``) and how a chunk's columns change the
    set-ups (``apply_arm(columns, setup)``, ``apply_panda(row, setup)``)."""

    name: str
    stream: int
    fields: Mapping[str, str]
    plants: tuple[str, ...]
    draw: Callable[[Mapping[str, Any], np.random.Generator, str], dict[str, float]]
    apply_arm: Callable[[Mapping[str, np.ndarray], ArmSetup], None] | None = None
    apply_panda: Callable[[Mapping[str, float], PandaSetup], None] | None = None
    experiments: tuple[str, ...] | None = None  # Panda experiments it applies to (None: all)
    default_for: tuple[str, ...] = ()  # plants on which it is drawn even without its table


def _range(table: Mapping[str, Any], key: str, default: float | list) -> tuple[float, float]:
    """``[low, high]`` or one number from a table (checked by :func:`check_tables`)."""
    value = table.get(key, default)
    if isinstance(value, (int, float)):
        return float(value), float(value)
    return float(value[0]), float(value[1])


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    low, high = bounds
    return low if low == high else float(rng.uniform(low, high))


# -- the draws ------------------------------------------------------------------------------
def _draw_goals(table: Mapping[str, Any], rng: np.random.Generator, plant: str) -> dict[str, float]:
    if plant == "panda":
        offset = float(table.get("offset", 0.0))
        return {f"goal_offset_{j + 1}": _uniform(rng, (-offset, offset)) for j in range(7)}
    low = np.broadcast_to(np.asarray(table.get("low", GOAL_BOX[0]), float), (2,))
    high = np.broadcast_to(np.asarray(table.get("high", GOAL_BOX[1]), float), (2,))
    return {f"goal_q{j + 1}": _uniform(rng, (low[j], high[j])) for j in range(2)}


def _draw_initial(table: Mapping[str, Any], rng: np.random.Generator, plant: str) -> dict[str, float]:
    spread = float(table.get("spread", 0.0))
    return {f"q0_offset_{j + 1}": _uniform(rng, (-spread, spread)) for j in range(2)}


def _draw_collision(table: Mapping[str, Any], rng: np.random.Generator, plant: str) -> dict[str, float]:
    # drawn in a fixed order whatever the probability, so changing it moves no other number
    hit = rng.uniform() < float(table.get("probability", 1.0))
    start = _uniform(rng, _range(table, "start", [0.0, 3.0]))
    duration = _uniform(rng, _range(table, "duration", [1.0, 3.0]))
    return {"collision_start": start if hit else 0.0, "collision_duration": duration if hit else 0.0}


def _draw_model_error(table: Mapping[str, Any], rng: np.random.Generator, plant: str) -> dict[str, float]:
    out = {}
    for key in ("mass", "inertia", "friction"):
        pct = float(table.get(key, 0.0))
        out[f"{key}_error_pct"] = _uniform(rng, (-pct, pct))
    return out


def _draw_noise(table: Mapping[str, Any], rng: np.random.Generator, plant: str) -> dict[str, float]:
    return {"noise_scale": _uniform(rng, _range(table, "scale", 1.0))}


# -- what the draws change ------------------------------------------------------------------
def _goals_arm(c: Mapping[str, np.ndarray], s: ArmSetup) -> None:
    s.goal = np.stack([c["goal_q1"], c["goal_q2"]], axis=1)


def _goals_panda(row: Mapping[str, float], s: PandaSetup) -> None:
    s.goal_offset = np.array([row[f"goal_offset_{j + 1}"] for j in range(7)])


def _initial_arm(c: Mapping[str, np.ndarray], s: ArmSetup) -> None:
    s.q0 = s.q0 + np.stack([c["q0_offset_1"], c["q0_offset_2"]], axis=1)


def _collision_arm(c: Mapping[str, np.ndarray], s: ArmSetup) -> None:
    s.collision_start, s.collision_duration = c["collision_start"], c["collision_duration"]


def _collision_panda(row: Mapping[str, float], s: PandaSetup) -> None:
    start, duration = row["collision_start"], row["collision_duration"]
    s.experiment["obstacle_window"] = (start, start + duration)


def _model_error_arm(c: Mapping[str, np.ndarray], s: ArmSetup) -> None:
    s.mass = 1.0 + c["mass_error_pct"] / 100.0
    s.inertia = 1.0 + c["inertia_error_pct"] / 100.0
    s.friction = 1.0 + c["friction_error_pct"] / 100.0


def _model_error_panda(row: Mapping[str, float], s: PandaSetup) -> None:
    s.mass = 1.0 + row["mass_error_pct"] / 100.0
    s.inertia = 1.0 + row["inertia_error_pct"] / 100.0
    s.damping = 1.0 + row["friction_error_pct"] / 100.0


def _noise_arm(c: Mapping[str, np.ndarray], s: ArmSetup) -> None:
    s.noise_scale = c["noise_scale"]


def _noise_panda(row: Mapping[str, float], s: PandaSetup) -> None:
    s.noise_scale = row["noise_scale"]


_BOTH = ("arm2dof", "panda")

#: table name -> perturbation, in the order of the trial table's columns.
PERTURBATIONS: dict[str, Perturbation] = {}


def register_perturbation(p: Perturbation) -> None:
    """Add a spec table (the faults' extension point); its name and stream must be new."""
    if p.name in PERTURBATIONS or any(q.stream == p.stream for q in PERTURBATIONS.values()):
        raise ValueError(f"a perturbation named {p.name!r} or with stream {p.stream} is registered already")
    PERTURBATIONS[p.name] = p


for _entry in (
    Perturbation(
        "goals",
        1,
        {
            "low": "arm: lowest goal per joint (rad)",
            "high": "arm: highest goal per joint (rad)",
            "offset": "Panda: +- offset of the set point per joint (rad)",
        },
        _BOTH,
        _draw_goals,
        _goals_arm,
        _goals_panda,
        default_for=("arm2dof",),
    ),
    Perturbation(
        "initial", 2, {"spread": "+- offset of q0 per joint (rad)"}, ("arm2dof",), _draw_initial, _initial_arm
    ),
    Perturbation(
        "collision",
        3,
        {
            "probability": "share of trials with a collision",
            "start": "window start [lo, hi] (s)",
            "duration": "window length [lo, hi] (s)",
        },
        _BOTH,
        _draw_collision,
        _collision_arm,
        _collision_panda,
        experiments=("collision",),
    ),
    Perturbation(
        "model_error",
        4,
        {
            "mass": "+- % on every link mass",
            "inertia": "+- % on every link inertia",
            "friction": "+- % on the joint friction (arm) or damping (Panda)",
        },
        _BOTH,
        _draw_model_error,
        _model_error_arm,
        _model_error_panda,
    ),
    Perturbation(
        "noise",
        5,
        {"scale": "factor [lo, hi] on the nominal sensor noise"},
        _BOTH,
        _draw_noise,
        _noise_arm,
        _noise_panda,
    ),
):
    register_perturbation(_entry)


def tables_for(spec_tables: Mapping[str, Mapping[str, Any]], plant: str) -> dict[str, Mapping[str, Any]]:
    """The tables a trial draws: the spec's, plus the defaults of the plant (the arm's goals)."""
    out: dict[str, Mapping[str, Any]] = {
        name: {} for name, p in PERTURBATIONS.items() if plant in p.default_for
    }
    out.update(spec_tables)
    return {name: out[name] for name in PERTURBATIONS if name in out}


# -- checks ---------------------------------------------------------------------------------
def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)


def _check_range(where: str, value: Any, error: type[Exception], minimum: float | None = None) -> None:
    """One number or [low, high] with low <= high (and >= ``minimum``)."""
    pair = [value, value] if _number(value) else value
    if not (isinstance(pair, list) and len(pair) == 2 and all(_number(v) for v in pair)):
        raise error(f"{where} must be a number or [low, high], got {value!r}")
    if pair[0] > pair[1]:
        raise error(f"{where} = {value!r} is an empty range: low must not exceed high")
    if minimum is not None and pair[0] < minimum:
        raise error(f"{where} = {value!r} must not go below {minimum}")


def _check_field(table: str, key: str, value: Any, error: type[Exception]) -> None:
    where = f"[{table}] {key}"
    if (table, key) in {("goals", "low"), ("goals", "high")}:
        values = value if isinstance(value, list) else [value]
        if len(values) not in (1, 2) or not all(_number(v) for v in values):
            raise error(f"{where} must be a number or one per joint [q1, q2], got {value!r}")
    elif key in ("start", "duration", "scale"):
        _check_range(where, value, error, minimum=0.0)
    elif key == "probability":
        if not (_number(value) and 0.0 <= value <= 1.0):
            raise error(f"{where} must be between 0 and 1, got {value!r}")
    elif not (_number(value) and 0.0 <= value < (100.0 if table == "model_error" else np.inf)):
        limit = "a percentage in [0, 100)" if table == "model_error" else "a number >= 0"
        raise error(f"{where} must be {limit}, got {value!r}")


def _check_goal_box(table: Mapping[str, Any], error: type[Exception]) -> None:
    low = np.broadcast_to(np.asarray(table.get("low", GOAL_BOX[0]), float), (2,))
    high = np.broadcast_to(np.asarray(table.get("high", GOAL_BOX[1]), float), (2,))
    if np.any(low > high):
        raise error(f"[goals] low = {low.tolist()} and high = {high.tolist()} make an empty range")


def check_tables(
    tables: Mapping[str, Any], plant: str, experiment: str | None, error: type[Exception]
) -> None:
    """Every table known, applicable to the plant (and experiment), every field known and valid."""
    for name, table in tables.items():
        p = PERTURBATIONS[name]
        if not isinstance(table, Mapping):
            raise error(f"[{name}] must be a table with fields {', '.join(p.fields)}")
        if plant not in p.plants:
            raise error(f"[{name}] does not apply to {plant}; it is for {', '.join(p.plants)}")
        if plant == "panda" and p.experiments is not None and experiment not in p.experiments:
            raise error(f"[{name}] applies to the Panda experiment(s) {', '.join(p.experiments)} only")
        for key, value in table.items():
            if key not in p.fields:
                raise error(f"unknown parameter {key!r} in [{name}]; it takes {', '.join(p.fields)}")
            _check_field(name, key, value, error)
        if name == "goals" and plant == "arm2dof":
            _check_goal_box(table, error)
        if name == "goals" and plant == "panda" and set(table) & {"low", "high"}:
            raise error("[goals] on the Panda takes offset (rad around the set point), not low/high")
        if name == "goals" and plant == "arm2dof" and "offset" in table:
            raise error(
                "[goals] on the 2-DOF arm takes low and high (rad per joint), not offset (Panda only)"
            )


# -- drawing a chunk --------------------------------------------------------------------------
def draw_columns(
    tables: Mapping[str, Mapping[str, Any]], plant: str, seed: int, trial_ids: np.ndarray
) -> dict[str, np.ndarray]:
    """The drawn columns of trials ``trial_ids``, arrays [B] by column name; each trial and
    table from its own generator (see the module docstring)."""
    columns: dict[str, list[float]] = {}
    for name, table in tables_for(tables, plant).items():
        p = PERTURBATIONS[name]
        for k in trial_ids:
            rng = np.random.Generator(
                np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(int(k), p.stream)))
            )
            for column, value in p.draw(table, rng, plant).items():
                columns.setdefault(column, []).append(value)
    return {column: np.asarray(values, float) for column, values in columns.items()}
