"""Any declared graph becomes a controller: :class:`GraphController`, built by naming roles.

    ctrl = GraphController(
        graph,
        sensors={"y_q": "y_q", "y_dq": "y_dq"},       # observed node -> the reading it takes
        actions=("u",),                              # latents the control stage solves
        inputs={"mu_g": "goal", "mu_g_dot": "goal_velocity"},
        predict={"x_hat": lambda b: A @ b["x"]},      # next tick's prior from this tick's beliefs
        inference=Descent({"x": 200.0}),              # or Exact()
        action=ActionMode(),                          # or ActionDescent(rate), SensorReflex(rate)
    )

Each tick has two stages (the paper's architecture, estimation feeds control, not back): the
beliefs move on the *estimation terms* (the factors that touch no action or plan latent),
then the action (and plan) latents take their mode given the beliefs (or descend, or, for
the AIC, follow the sensors' chain rule). An affine graph gets the compiled tick the paper's
controllers have: the whole tick, the prediction rule folded in, one precomposed map of
v = [z, w] run by :class:`~factorgraph_ai.models._tick.FusedTick` (compiled with numba when
installed), F and the position sensor's SPE read from one more product. A nonlinear graph
gets a Gauss-Newton tick (:mod:`.graph_nonlinear`). Roles are checked at construction
(:class:`~factorgraph_ai.models.graph_roles.RoleError`). See docs/custom-model.md.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai import AffineStep, FactorGraph, IndeterminateError, spectral_radius

from ._controller import Controller, fits_tick, integral_clamp_of, per_joint, torque_limits_of
from ._tick import TickSlots
from .graph_roles import (
    INPUTS,
    ActionDescent,
    ActionMode,
    Descent,
    Exact,
    Integral,
    RoleError,
    SensorReflex,
    check_given_roles,
    check_latent_roles,
    check_mapping,
    check_strategy,
    names_of,
    probe_rule,
    resolve_sensors,
)

__all__ = ["GraphController"]


class GraphController(Controller):
    """A controller from a user's FactorGraph and the roles of its nodes (module docstring).

    ``dt`` the tick [s]; ``torque_limits`` clip the command (a projection, after inference);
    ``couple=True`` lets the beliefs descend the whole F (action terms included)."""

    def __new__(cls, graph: FactorGraph, **roles: Any) -> GraphController:
        if cls is GraphController and isinstance(graph, FactorGraph) and _is_nonlinear(graph):
            from .graph_nonlinear import NonlinearGraphController

            return super().__new__(NonlinearGraphController)
        return super().__new__(cls)

    def __init__(
        self,
        graph: FactorGraph,
        *,
        sensors: Mapping[str, str],
        actions: Sequence[str] = (),
        beliefs: Sequence[str] | None = None,
        plan: Sequence[str] = (),
        command: str | None = None,
        inputs: Mapping[str, str] | None = None,
        predict: Mapping[str, Callable] | None = None,
        starts: Mapping[str, str] | None = None,
        integral: Integral | None = None,
        inference: Exact | Descent = Exact(),
        action: ActionMode | ActionDescent | SensorReflex = ActionMode(),
        dt: float = 1e-3,
        torque_limits: ArrayLike | None = None,
        couple: bool = False,
    ) -> None:
        if not isinstance(graph, FactorGraph):
            raise RoleError(f"GraphController takes a FactorGraph, got {type(graph).__name__}")
        check_strategy(inference, (Exact, Descent), "inference")
        check_strategy(action, (ActionMode, ActionDescent, SensorReflex), "action")
        if integral is not None:
            check_strategy(integral, (Integral,), "integral")
        self.inference, self.action_rule, self.couple = inference, action, bool(couple)
        self.integral_role = integral
        self._roles(
            graph, sensors, actions, beliefs, plan, command, inputs or {}, predict or {}, starts or {}
        )
        n = int(self._sensors["y_q"].entries.size)
        super().__init__(graph, n, dt, sensor_factor=self._sensors["y_q"].factor)
        self._dense_maps()
        self._locate(integral, torque_limits)
        self._rebuild_tick()

    # -- roles -----------------------------------------------------------------------------------
    def _roles(self, graph, sensors, actions, beliefs, plan, command, inputs, predict, starts) -> None:
        """Resolve and check every role against the graph (RoleError naming the node)."""
        fe = graph.compile()
        for role, value in (
            ("sensors", sensors),
            ("inputs", inputs),
            ("predict", predict),
            ("starts", starts),
        ):
            check_mapping(value, role)
        self._sensors = resolve_sensors(graph, fe, sensors)
        self.actions, self.plan = names_of(actions, "actions"), names_of(plan, "plan")
        beliefs = None if beliefs is None else names_of(beliefs, "beliefs")
        control = set(self.actions) | set(self.plan)
        self.beliefs_names = tuple(
            [n.name for n in graph.latents if n.name not in control] if beliefs is None else beliefs
        )
        check_latent_roles(graph, self.beliefs_names, self.actions, self.plan)
        if not self.beliefs_names:
            raise RoleError(
                f"no latent is left to be a belief (actions {self.actions}, plan {self.plan}); "
                "the controller infers at least the state the sensors read"
            )
        unassigned = [n.name for n in graph.latents if n.name not in control | set(self.beliefs_names)]
        if unassigned:
            raise RoleError(f"latent(s) {unassigned} have no role: name them in beliefs=, actions= or plan=")
        self._check_action_rule(command)
        bad = {k: v for k, v in inputs.items() if v not in INPUTS}
        if bad:
            raise RoleError(f"inputs: {bad}; a given input per tick takes one of {INPUTS}")
        given = {k: "inputs" for k in inputs} | {k: "predict" for k in predict}
        if self._integral_node is not None:
            given[self._integral_node] = "integral"
        check_given_roles(graph, given)
        self._inputs = {v: k for k, v in inputs.items()}
        if "goal" not in self._inputs:
            raise RoleError("inputs: no given node takes the goal; e.g. inputs={'mu_g': 'goal'}")
        self.uses_velocity_reference = "goal_velocity" in self._inputs
        self._predict, self._starts = dict(predict), dict(starts)
        self._check_starts(graph)

    @property
    def _integral_node(self) -> str | None:
        integral = getattr(self, "integral_role", None)
        return None if integral is None else integral.node

    def _check_action_rule(self, command: str | None) -> None:
        if isinstance(self.action_rule, SensorReflex):
            if self.actions:
                raise RoleError("action=SensorReflex(...) acts through the sensors: give no action latents")
            self.command = None
            return
        if not self.actions:
            raise RoleError(f"action={self.action_rule!r} needs action latents: actions=('u',)")
        self.command = self.actions[0] if command is None else command
        if self.command not in self.actions:
            raise RoleError(f"command '{self.command}' is not one of the actions {self.actions}")

    def _check_starts(self, graph: FactorGraph) -> None:
        for latent, given in self._starts.items():
            if latent not in self.beliefs_names or given not in self._predict:
                raise RoleError(
                    f"starts: '{latent}' -> '{given}'; a belief can start from a predicted given input "
                    f"(beliefs {self.beliefs_names}, predicted {sorted(self._predict)})"
                )
            if graph.nodes[latent].size != graph.nodes[given].dim:
                raise RoleError(f"starts: '{latent}' and '{given}' differ in size")

    def _dense_maps(self) -> None:
        """The fused tick needs the dense maps: a large affine graph (a long horizon) is recompiled dense."""
        if self.fe.is_sparse:
            self.fe = self.graph.compile(backend="dense")

    def _locate(self, integral: Integral | None, torque_limits: ArrayLike | None) -> None:
        """Where the readings' beliefs and the command sit; the prediction rules probed."""
        lay, n = self.fe.layout, self.n
        self._pos = _contiguous(self._sensors["y_q"].entries, "the position sensor")
        self._vel = _contiguous(self._sensors["y_dq"].entries, "the velocity sensor")
        if self._vel.stop - self._vel.start != n:
            raise RoleError(f"the velocity sensor reads {self._vel.stop - self._vel.start} entries, not {n}")
        for role, node in self._inputs.items():
            if lay.w_slices[node].stop - lay.w_slices[node].start != n:
                raise RoleError(f"inputs: '{node}' ({role}) must have {n} entries, one per joint")
        self._u = None if self.command is None else self._command_slice()
        self.torque_limits = torque_limits_of(torque_limits, n)
        self.integral_clamp = None
        if integral is not None:
            self.integral_clamp = integral_clamp_of(integral.clamp, n, "integral clamp")
            if integral.sides not in (1, 2):
                raise RoleError(f"integral: sides must be 1 or 2, got {integral.sides!r}")
        self._rules = {name: probe_rule(rule, self.fe, name) for name, rule in self._predict.items()}

    def _command_slice(self) -> slice:
        command = str(self.command)
        node = self.fe.layout.nodes[command]
        start = self.fe.layout.z_slices[command].start
        if node.dim != self.n:
            raise RoleError(f"command '{self.command}' has {node.dim} entries; the plant takes {self.n}")
        return slice(start, start + self.n)

    # -- the tick ---------------------------------------------------------------------------------
    def _control_names(self) -> list[str]:
        return list(self.actions) + list(self.plan)

    def estimation_terms(self) -> list[str] | None:
        """The factors the beliefs move on: those touching no action or plan latent (None: all)."""
        control = set(self._control_names())
        if self.couple or not control:
            return None
        return [f.name for f in self.graph.factors if not control & set(f.node_names())]

    def _estimation_step(self) -> AffineStep:
        fe, terms = self.fe, self.estimation_terms()
        if isinstance(self.inference, Exact):
            return _restricted_mode(fe, list(self.beliefs_names), terms)
        rate = _belief_rates(self.inference.rate, self.beliefs_names, fe.layout.latent_names)
        step = fe.descent_step(rate, self.dt, terms=terms)
        composed = step
        for _ in range(int(self.inference.steps) - 1):
            composed = composed.then(step)
        return composed

    def _control_step(self) -> AffineStep:
        fe, rule = self.fe, self.action_rule
        if isinstance(rule, ActionMode):
            try:
                return fe.conditional_mode(self._control_names())
            except IndeterminateError as exc:
                raise RoleError(
                    f"the plan is undetermined: {exc}; give every future state and action a factor "
                    "(dynamics, a prior) that pins it"
                ) from None
        assert isinstance(rule, ActionDescent)  # SensorReflex has no control step (see _tick_map)
        zero = dict.fromkeys(fe.layout.latent_names, 0.0)
        rates = {**zero, **_belief_rates(rule.rate, self.actions, fe.layout.latent_names)}
        return fe.descent_step(rates, self.dt)

    def _tick_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, t0) on v = [z, w]: estimation, then control; the AIC's du beside z_new."""
        est = self._estimation_step()
        if isinstance(self.action_rule, SensorReflex):
            return self._reflex_map(est)
        act = self._control_step()
        if isinstance(self.action_rule, ActionMode):
            return act.then(est).then(act).fused()  # acting on the updated belief, as the u-AIC
        return est.alongside(act).fused()  # the flow moves both from the tick-k values

    def _reflex_map(self, est: AffineStep) -> tuple[np.ndarray, np.ndarray]:
        """[z_new, du] with du = -dt rate sum_s dF/dy_s at the tick-k values (dy/du = I)."""
        maps, lay, n = self.fe.maps.gradient_maps(), self.fe.layout, self.n
        pick = np.zeros((lay.nw, n))
        for sensor in self._sensors.values():
            pick[lay.w_slices[sensor.node]] = np.eye(n)
        rate = getattr(self.action_rule, "rate", 0.0)  # SensorReflex's (see _tick_map)
        scale = -self.dt * per_joint(rate, n, "SensorReflex.rate")
        step_t, step_0 = est.fused()
        grad_y = np.vstack([maps.wz.T, maps.ww.T]) @ pick
        return np.hstack([step_t, grad_y * scale]), np.concatenate([step_0, maps.w0 @ pick * scale])

    def _build_tick(self) -> None:
        step, step0 = self._tick_map()
        S, s0, inputs_of_v, w0 = self._prediction_maps()
        if S is not None:
            step0 = s0 @ step + step0
            step = S @ step
        maps = self._readout_maps(step, step0, inputs_of_v)
        if w0 is not None:  # an affine rule's constant reaches the residuals too
            whitened_inputs = self.fe.maps.whitened_maps(None)[1]
            maps = dataclasses.replace(maps, readout0=maps.readout0 + w0 @ whitened_inputs)
        self._install_tick(maps, self._tick_slots())

    def _prediction_maps(self) -> tuple:
        """(S, s0, inputs_of_v, w0): [z, w] @ S + s0 is where the tick starts, each affine rule's
        prediction folded in (and ``starts``' latents replaced by it); the graph sees w = v @
        inputs_of_v + w0. (None, None, [0; I], None) without affine rules."""
        lay, nz = self.fe.layout, self._nz
        inputs_of_v = self._plain_inputs()
        affine = {name: rule for name, rule in self._rules.items() if rule is not None}
        if not affine:
            return None, None, inputs_of_v, None
        S, s0, w0 = np.eye(nz + lay.nw), np.zeros(nz + lay.nw), np.zeros(lay.nw)
        columns = np.arange(nz + lay.nw)
        for name, (M, m0) in affine.items():
            cols = columns[self._w[name]]
            targets = [cols] + [columns[lay.z_slices[z]] for z, g in self._starts.items() if g == name]
            for target in targets:
                S[:, target], S[:nz, target], s0[target] = 0.0, M, m0
            inputs_of_v[:nz, cols - nz], inputs_of_v[cols], w0[cols - nz] = M, 0.0, m0
        return S, s0, inputs_of_v, (w0 if np.any(w0) else None)

    def _tick_slots(self) -> TickSlots:
        w, lay = self._w, self.fe.layout
        offset = {role: lay.w_slices[node].start for role, node in self._inputs.items()}
        integral = self.integral_role
        reflex = isinstance(self.action_rule, SensorReflex)
        return TickSlots(
            self.n,
            y_q=lay.w_slices[self._sensors["y_q"].node].start,
            y_dq=lay.w_slices[self._sensors["y_dq"].node].start,
            goal=offset["goal"],
            goal_velocity=offset.get("goal_velocity"),
            u_from=slice(0, self.n) if reflex or self._u is None else self._u,
            accumulate=reflex,
            integral=None if integral is None else w[integral.node].start - self._nz,
            integral_of=None if integral is None else self._pos.start,
            clamp_mode=0 if self.integral_clamp is None else integral.sides,  # type: ignore[union-attr]
            clamp=self.integral_clamp,
            limits=self.torque_limits,
        )

    # -- stability (the plan's rows do not feed back, so only the fed-back block is checked) --------
    def _fed_back(self) -> np.ndarray:
        return np.flatnonzero(np.any(self._tick.T[: self._nz] != 0.0, axis=1))

    def _recursion(self) -> np.ndarray:
        keep = self._fed_back()
        return self._tick.T[np.ix_(keep, keep)]

    def _radius(self) -> tuple[float, int]:
        keep = self._fed_back()
        if keep.size == 0:
            return 0.0, 0
        radius, entry = spectral_radius(self._recursion().T)
        return radius, int(keep[entry])

    def _build_graph(self) -> FactorGraph:
        return self.graph

    def _position_slice(self) -> slice:
        return self._pos

    # -- interface --------------------------------------------------------------------------------
    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> GraphController:
        q0 = self._shape(q0, "q0")
        dq0 = np.zeros_like(q0) if dq0 is None else self._shape(dq0, "dq0")
        batch = self._batch_of(q0, dq0)
        shape = q0.shape[:-1] if batch is None else (batch,)
        z0 = np.zeros(shape + (self._nz,))
        z0[..., self._pos], z0[..., self._vel] = np.broadcast_to(q0, shape + (self.n,)), dq0
        start = None if self.integral_role is None else np.zeros(shape + (self.n,))
        self._allocate(batch, z0, start)
        tick = self._tick
        self._mu_views, self._mu_p_views = tick.z_views(self._pos), tick.z_views(self._vel)
        self._python_rules = {k: self._predict[k] for k, rule in self._rules.items() if rule is None}
        return self

    def step(
        self, y_q: ArrayLike, y_dq: ArrayLike, goal: ArrayLike, goal_velocity: ArrayLike | None = None
    ) -> np.ndarray:
        tick = self._begin_tick()
        if not self.uses_velocity_reference:
            goal_velocity = None
        if goal is None or not fits_tick(self._input_shape, y_q, y_dq, goal, goal_velocity):
            inputs = {"y_q": y_q, "y_dq": y_dq, "goal": goal, "goal_velocity": goal_velocity}
            y_q, y_dq, goal, goal_velocity = self._fit_inputs(inputs)
        if self._python_rules:
            self._write_predictions(tick)
        if not tick.tick(y_q, y_dq, goal, goal_velocity):  # type: ignore[arg-type]
            self._raise_nonfinite({"y_q": y_q, "y_dq": y_dq, "goal": goal, "goal_velocity": goal_velocity})
        return tick.u_views[tick.turn]

    def _write_predictions(self, tick: Any) -> None:
        """A rule that is not affine runs here, on the beliefs the tick starts from."""
        lay, v = self.fe.layout, tick.now_v()
        rows = v.reshape(-1, v.shape[-1])
        for name, rule in self._python_rules.items():
            dim = lay.w_slices[name].stop - lay.w_slices[name].start
            for row in rows:
                value = np.asarray(rule(lay.unpack(row[: self._nz])), dtype=float).reshape(dim)
                row[self._w[name]] = value
                for latent in (z for z, g in self._starts.items() if g == name):
                    row[lay.z_slices[latent]] = value

    def _tick_inputs(self) -> np.ndarray:
        w = self._tick.last_inputs().copy()
        for name, rule in self._rules.items():
            if rule is not None:  # folded into the map: the prediction the graph saw
                w[..., self.fe.layout.w_slices[name]] = self._tick.last_z() @ rule[0] + rule[1]
        return w

    def plan_of(self) -> dict:
        """The current beliefs and plan by latent name (a family: [count, size])."""
        return self.beliefs()


def _is_nonlinear(graph: FactorGraph) -> bool:
    return any(not f.residual.is_affine for f in graph.factors)


def _contiguous(entries: np.ndarray, what: str) -> slice:
    if entries.size and np.array_equal(entries, np.arange(entries[0], entries[0] + entries.size)):
        return slice(int(entries[0]), int(entries[0]) + entries.size)
    raise RoleError(
        f"{what} reads entries {entries.tolist()} of the beliefs; it must read one contiguous block"
    )


def _belief_rates(rate: Any, names: Sequence[str], latents: Sequence[str]) -> dict:
    """A rate per latent: the given one for ``names``, 0 for the others."""
    if isinstance(rate, Mapping):
        unknown = [k for k in rate if k not in names]
        if unknown:
            raise RoleError(f"rate names {unknown}, which are not among {list(names)}")
        given = dict(rate)
    else:
        given = dict.fromkeys(names, rate)
    return {name: given.get(name, 0.0) for name in latents}


def _restricted_mode(fe: Any, free: list[str], terms: list[str] | None) -> AffineStep:
    """The step setting ``free`` to the exact minimiser of ``terms`` (all: None) given the rest."""
    try:
        return fe.conditional_mode(free, terms=terms)
    except IndeterminateError:
        raise RoleError(
            f"inference=Exact(): the beliefs {free} are not determined by their terms {terms}"
        ) from None
