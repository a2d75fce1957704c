"""The Gauss-Newton tick of a :class:`~factorgraph_ai.models.GraphController` whose graph has
nonlinear means (its maps change with the point, so no precomposed tick exists).

Per tick: the inputs are written (readings, goal, the integral, each prediction rule run on
the beliefs the tick starts from, ``starts`` replaced by their prediction), then

- ``inference=Exact()``: the joint mode of every latent (beliefs, actions, plan) by
  Gauss-Newton, warm-started from the last tick's solution (``fe.mode(init=...)``);
- ``inference=Descent(rate, steps)``: the paper's gradient flow on all of F, the actions at
  ``ActionDescent``'s rate (0 with ``ActionMode``: the mode then follows in closed form is not
  available for a nonlinear graph, so use ``Exact()`` for a mode);
- ``SensorReflex``: u <- u - dt rate sum_s dF/dy_s, from the compiled gradient.

Estimation and control are solved jointly here (a nonlinear graph's restricted terms are not
a fixed map); F and the position sensor's SPE are read at the new beliefs. Batches run row by
row through the same calls.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai import DataError, FactorGraph

from .graph_controller import GraphController
from .graph_roles import ActionDescent, ActionMode, Descent, Exact, SensorReflex

__all__ = ["NonlinearGraphController"]


class NonlinearGraphController(GraphController):
    """GraphController for a graph with nonlinear means (see the module docstring)."""

    def _dense_maps(self) -> None:
        if isinstance(self.inference, Descent) and isinstance(self.action_rule, ActionMode) and self.actions:
            from .graph_roles import RoleError

            raise RoleError(
                "a nonlinear graph's action mode is solved jointly: use inference=Exact() with "
                "action=ActionMode(), or action=ActionDescent(rate) with inference=Descent(...)"
            )

    def _rebuild_tick(self, learned: list[str] | None = None) -> None:
        self._state: dict[str, Any] = {}

    def _build_tick(self) -> None:  # no fixed map: see _tick_once
        return None

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> NonlinearGraphController:
        q0 = self._shape(q0, "q0")
        dq0 = np.zeros_like(q0) if dq0 is None else self._shape(dq0, "dq0")
        batch = self._batch_of(q0, dq0)
        shape = q0.shape[:-1] if batch is None else (batch,)
        self._batch, self._input_shape = batch, shape + (self.n,)
        z = np.zeros(shape + (self._nz,))
        z[..., self._pos], z[..., self._vel] = np.broadcast_to(q0, shape + (self.n,)), dq0
        self._state = dict(
            z=z,
            w=np.zeros(shape + (self._nw,)),
            u=np.zeros(shape + (self.n,)),
            readouts=np.full(shape + (2,), np.nan),
            integral=np.zeros(shape + (self.n,)),
        )
        return self

    def step(
        self, y_q: ArrayLike, y_dq: ArrayLike, goal: ArrayLike, goal_velocity: ArrayLike | None = None
    ) -> np.ndarray:
        if not self._state:
            raise DataError("NonlinearGraphController: call reset(q0, dq0) before step()")
        if not self.uses_velocity_reference:
            goal_velocity = None
        inputs = {"y_q": y_q, "y_dq": y_dq, "goal": goal, "goal_velocity": goal_velocity}
        y_q, y_dq, goal, goal_velocity = self._fit_inputs(inputs)
        w = self._inputs_of_tick(y_q, y_dq, goal, goal_velocity)
        z = self._tick_once(self._state["z"], w)
        self._state["readouts"] = self._read_out(z, w)
        self._state["z"], self._state["w"] = z, w
        return self._state["u"]

    def _inputs_of_tick(self, y_q, y_dq, goal, goal_velocity) -> np.ndarray:
        st, lay, z = self._state, self.fe.layout, self._state["z"]
        w = np.zeros(z.shape[:-1] + (self._nw,))
        w[..., lay.w_slices[self._sensors["y_q"].node]] = y_q
        w[..., lay.w_slices[self._sensors["y_dq"].node]] = y_dq
        w[..., lay.w_slices[self._inputs["goal"]]] = goal
        if goal_velocity is not None:
            w[..., lay.w_slices[self._inputs["goal_velocity"]]] = goal_velocity
        if self.integral_role is not None:
            integral = st["integral"] + goal - z[..., self._pos]
            if self.integral_clamp is not None:
                integral = np.minimum(integral, self.integral_clamp)
                if self.integral_role.sides == 2:
                    integral = np.maximum(integral, -self.integral_clamp)
            st["integral"] = integral
            w[..., lay.w_slices[self.integral_role.node]] = integral
        for name, rule in self._predict.items():
            value = np.stack([np.asarray(rule(lay.unpack(row)), float) for row in z.reshape(-1, self._nz)])
            w[..., lay.w_slices[name]] = value.reshape(z.shape[:-1] + (-1,))
        return w

    def _started(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        z = z.copy()
        lay = self.fe.layout
        for latent, given in self._starts.items():
            z[..., lay.z_slices[latent]] = w[..., lay.w_slices[given]]
        return z

    def _tick_once(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        fe, lay, st = self.fe, self.fe.layout, self._state
        start = self._started(z, w)
        if isinstance(self.action_rule, SensorReflex):
            du = -self.dt * np.asarray(self.action_rule.rate, float) * self._sensor_gradient(z, w)
        if isinstance(self.inference, Exact):
            new = fe.mode(lay.unpack(w, "data"), init=lay.unpack(start))
        else:
            rates = dict.fromkeys(lay.latent_names, 0.0)
            rates.update(_rates(self.inference.rate, self.beliefs_names))
            if isinstance(self.action_rule, ActionDescent):
                rates.update(_rates(self.action_rule.rate, self.actions))
            new = fe.descend(lay.unpack(start), lay.unpack(w, "data"), rates, self.dt, self.inference.steps)
        z_new, _ = fe.pack_beliefs(new)
        z_new = np.broadcast_to(z_new, z.shape).copy()
        u = st["u"] + du if isinstance(self.action_rule, SensorReflex) else z_new[..., self._u]
        if self.torque_limits is not None:
            u = np.clip(u, -self.torque_limits, self.torque_limits)
        st["u"] = u
        return z_new

    def _sensor_gradient(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        lay = self.fe.layout
        names = [s.node for s in self._sensors.values()]
        grad = self.fe.gradient(lay.unpack(z), lay.unpack(w, "data"), wrt=names)
        return sum(grad[name] for name in names)

    def _read_out(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        fe, lay = self.fe, self.fe.layout
        value = np.asarray(fe.value(lay.unpack(z), lay.unpack(w, "data")), float)
        spe = np.asarray(fe.term_quadratic(self._sensor_factor, z, w), float)
        return np.stack(np.broadcast_arrays(value, spe), axis=-1)

    # -- read-outs ----------------------------------------------------------------------------
    @property
    def z(self) -> np.ndarray:
        return self._state["z"]

    @property
    def u(self) -> np.ndarray:
        return self._state["u"]

    def _tick_inputs(self) -> np.ndarray:
        return self._state["w"]

    @property
    def mu(self) -> np.ndarray:
        return self._state["z"][..., self._pos]

    @property
    def mu_p(self) -> np.ndarray:
        return self._state["z"][..., self._vel]

    @property
    def free_energy(self) -> float | np.ndarray:
        f = self._state["readouts"][..., 0]
        return float(f) if np.ndim(f) == 0 else f

    @property
    def spe(self) -> float | np.ndarray:
        s = self._state["readouts"][..., 1]
        return float(s) if np.ndim(s) == 0 else s

    def position_std(self) -> np.ndarray:
        raise DataError(
            "a nonlinear graph's covariance depends on the point: use fe.covariance(data, beliefs=...)"
        )

    def _build_graph(self) -> FactorGraph:
        return self.graph


def _rates(rate: Any, names: tuple[str, ...]) -> dict:
    return dict(rate) if isinstance(rate, dict) else dict.fromkeys(names, rate)
