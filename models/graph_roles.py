"""The roles that turn a factor graph into a controller, and their checks at construction.

A :class:`~factorgraph_ai.models.GraphController` is told which node plays which part:

- ``sensors``: observed node -> the reading it takes (``"y_q"`` or ``"y_dq"``, the arguments
  of ``step``); its factor's mean must pick latent entries (the position or velocity belief).
- ``beliefs``: the latents estimated from the sensors (default: every latent that is not an
  action or part of the plan).
- ``actions``: the latents the control stage solves; ``command`` the one applied (a family's
  first member); ``plan``: further latents solved with the actions (future states).
- ``inputs``: given node -> ``"goal"`` or ``"goal_velocity"``, written every tick.
- ``predict``: given node -> a rule forming it from the beliefs the tick starts from (the last
  tick's), ``{"x_hat": lambda b: A @ b["x"]}``; ``starts``: latent -> the predicted given input
  its inference starts from (predict, then correct).
- ``integral``: an :class:`Integral`, the per-tick sum of (goal - position belief).

Inference strategies: :class:`Exact` or :class:`Descent` for the beliefs; :class:`ActionMode`,
:class:`ActionDescent` or :class:`SensorReflex` (the AIC's chain rule, no action latent) for
the action. Every bad role is a :class:`RoleError` naming the node and how to fix it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai import FactorGraph, FreeEnergy, ModelError

__all__ = [
    "RoleError",
    "Exact",
    "Descent",
    "ActionMode",
    "ActionDescent",
    "SensorReflex",
    "Integral",
    "READINGS",
    "INPUTS",
    "LinearPrediction",
]

#: what a sensor node can take: the arguments of ``step``
READINGS = ("y_q", "y_dq")
#: what a given node can take each tick
INPUTS = ("goal", "goal_velocity")


class RoleError(ModelError):
    """A role that does not fit the graph: a sensor that is not observed, an action no factor
    touches, a prediction rule of the wrong shape, an undetermined plan."""


@dataclass(frozen=True)
class Exact:
    """The beliefs jump to the exact minimiser of their (estimation) terms every tick."""


@dataclass(frozen=True)
class Descent:
    """``steps`` steps of the paper's gradient flow at ``rate`` (a scalar or {latent: rate})."""

    rate: Any
    steps: int = 1


@dataclass(frozen=True)
class ActionMode:
    """The action (and plan) latents to their exact mode given the beliefs (the u-AIC's action)."""


@dataclass(frozen=True)
class ActionDescent:
    """``steps`` gradient steps on the action (and plan) latents at ``rate`` (the paper's flow)."""

    rate: Any
    steps: int = 1


@dataclass(frozen=True)
class SensorReflex:
    """The AIC's action, no latent: u <- u - dt rate sum_s dF/dy_s (dy/du taken as I)."""

    rate: Any


@dataclass(frozen=True)
class Integral:
    """Given node ``node`` holds I = I_last + goal - mu each tick (mu: the position belief),
    clamped to +-clamp (``sides=2``) or from above only (``sides=1``, the authors' script)."""

    node: str
    clamp: ArrayLike | None = None
    sides: int = 2


@dataclass(frozen=True)
class Sensor:
    """One resolved sensor: its node, factor, and the belief entries its mean picks."""

    node: str
    reading: str
    factor: str
    entries: np.ndarray


def check_strategy(value: object, kinds: tuple[type, ...], what: str) -> None:
    if not isinstance(value, kinds):
        names = ", ".join(k.__name__ for k in kinds)
        raise RoleError(f"{what} must be one of {names}, got {value!r}")


def check_mapping(value: object, what: str) -> None:
    """A role given as a dict (node -> role), or a RoleError naming the role and the form it takes."""
    if not isinstance(value, Mapping):
        raise RoleError(f"{what} must be a dict from node name to role, got {type(value).__name__} {value!r}")


def names_of(value: object, what: str) -> tuple[str, ...]:
    """Node names given as a sequence of strings; one bare string is refused (it would be read letter
    by letter) with a RoleError showing the tuple to write."""
    if isinstance(value, str):
        raise RoleError(f"{what} takes a sequence of node names; write {what}=({value!r},)")
    try:
        names: tuple[object, ...] = tuple(value)  # type: ignore[call-overload,arg-type]
    except TypeError:
        raise RoleError(f"{what} takes a sequence of node names, got {value!r}") from None
    bad = [n for n in names if not isinstance(n, str)]
    if bad:
        raise RoleError(f"{what}: node names are strings, got {bad!r}")
    return tuple(str(n) for n in names)


def node_kind(graph: FactorGraph, name: str, what: str) -> str:
    """The kind of node ``name`` ('latent', 'observed', 'given'), or a RoleError naming the nodes."""
    if name not in graph.nodes:
        raise RoleError(
            f"{what}: graph '{graph.name}' has no node '{name}'; its nodes are {', '.join(graph.nodes)}"
        )
    return graph.nodes[name].kind


def resolve_sensors(graph: FactorGraph, fe: FreeEnergy, sensors: Mapping[str, str]) -> dict[str, Sensor]:
    """reading -> Sensor; each must be an observed node, both readings taken, means picking beliefs."""
    out: dict[str, Sensor] = {}
    for node, reading in sensors.items():
        kind = node_kind(graph, node, "sensors")
        if kind != "observed":
            raise RoleError(
                f"sensors: node '{node}' is {kind}, not observed; "
                f"declare it with graph.observed('{node}', dim)"
            )
        if reading not in READINGS or reading in out:
            raise RoleError(f"sensors: '{node}' -> {reading!r}; map one node to each of {READINGS}")
        out[reading] = Sensor(node, reading, *_sensor_factor(graph, fe, node))
    missing = [r for r in READINGS if r not in out]
    if missing:
        raise RoleError(
            f"sensors: no node takes {', '.join(missing)}; the controller reads a position and a "
            "velocity sensor, e.g. sensors={'y_q': 'y_q', 'y_dq': 'y_dq'}"
        )
    return out


def _sensor_factor(graph: FactorGraph, fe: FreeEnergy, node: str) -> tuple[str, np.ndarray]:
    """The one factor whose target is ``node`` and the latent entries its mean picks."""
    factors = [f for f in graph.factors if node in f.node_names()]
    if len(factors) != 1:
        raise RoleError(
            f"sensors: '{node}' is in {len(factors)} factors; "
            "a sensor needs exactly one, y ~ N(mean(beliefs))"
        )
    rows = fe.term_rows(factors[0].name)
    coef = -fe.assembly.A[rows].toarray()
    picks = [np.flatnonzero(row) for row in coef]
    if not all(p.size == 1 and row[p[0]] == 1.0 for p, row in zip(picks, coef)):
        raise RoleError(
            f"sensors: the mean of factor '{factors[0].name}' is not a pick of belief entries; "
            f"write it as y ~ N(x[a:b]) (the position or velocity part of a latent)"
        )
    return factors[0].name, np.array([p[0] for p in picks])


def probe_rule(rule: Callable, fe: FreeEnergy, target: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(M [nz, dim], m0 [dim]) with rule(beliefs of z) = z @ M + m0 when the rule is affine
    (probed on the unit vectors and checked at a random point), None when it is not."""
    lay = fe.layout
    dim = lay.w_slices[target].stop - lay.w_slices[target].start
    m0 = call_rule(rule, lay.unpack(np.zeros(lay.nz)), target, dim)
    M = np.stack([call_rule(rule, lay.unpack(e), target, dim) - m0 for e in np.eye(lay.nz)]).reshape(
        lay.nz, dim
    )
    z = np.random.default_rng(0).normal(size=lay.nz)
    if np.allclose(call_rule(rule, lay.unpack(z), target, dim), z @ M + m0, rtol=1e-9, atol=1e-9):
        return M, m0
    return None


def call_rule(rule: Callable, beliefs: dict, target: str, dim: int) -> np.ndarray:
    """The rule's value, checked to be ``dim`` finite numbers (RoleError otherwise)."""
    try:
        value = np.asarray(rule(beliefs), dtype=float)
    except (TypeError, ValueError, KeyError, IndexError) as exc:
        raise RoleError(f"predict['{target}']: the rule failed on beliefs {sorted(beliefs)}: {exc}") from None
    if value.shape != (dim,):
        raise RoleError(
            f"predict['{target}']: the rule returns shape {value.shape}; '{target}' takes {dim} values"
        )
    return value


def check_latent_roles(graph: FactorGraph, beliefs: tuple, actions: tuple, plan: tuple) -> None:
    """Every named latent is one, in one role; every action and plan latent is in some factor."""
    for role, names in (("beliefs", beliefs), ("actions", actions), ("plan", plan)):
        for name in names:
            kind = node_kind(graph, name, role)
            if kind != "latent":
                raise RoleError(f"{role}: node '{name}' is {kind}; only latents can be {role}")
    named = list(beliefs) + list(actions) + list(plan)
    twice = sorted({n for n in named if named.count(n) > 1})
    if twice:
        raise RoleError(f"latent(s) {twice} have two roles; each latent is a belief, an action or plan")
    touched = {name for f in graph.factors for name in f.node_names()}
    for name in list(actions) + list(plan):
        if name not in touched:
            raise RoleError(
                f"actions: no factor touches '{name}', so nothing sets it; add a prior on it "
                f"(e.g. graph.gaussian({name}, mean=..., variance=...)) or drop it from the roles"
            )


def check_given_roles(graph: FactorGraph, given: Mapping[str, str]) -> None:
    """Every given node has exactly one role (an input, a prediction or the integral)."""
    for name, role in given.items():
        kind = node_kind(graph, name, role)
        if kind != "given":
            raise RoleError(f"{role}: node '{name}' is {kind}; only given inputs can be written per tick")
    for node in graph.inputs:
        if node.kind == "given" and node.name not in given:
            raise RoleError(
                f"given input '{node.name}' has no role: name it in inputs= (goal, goal_velocity), "
                "predict= (a rule of the beliefs) or integral="
            )


@dataclass(frozen=True)
class LinearPrediction:
    """A ``predict`` rule ``beliefs -> matrix @ beliefs[latent]`` that pickles, unlike a lambda,
    so a controller built with it survives a pickle round trip (models/_state.py)."""

    matrix: np.ndarray
    latent: str = "x"

    def __call__(self, beliefs: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.matrix @ beliefs[self.latent]
