"""Extra sensors and run-time sensor gates for the AIC and the u-AIC (a mixin of both).

Without ``sensors=`` a controller has no bank and its tick is untouched (every number as
before). With them, each tick adds to the compiled tick's result the change the gates and
the extra sensors make to the free energy's gradient:

- the joint encoders' term p(y_q | mu), scaled per joint by its gate g_e (1: in, 0: out),
  adds (g_e - 1) dF_e/dmu, taken from that factor's compiled gradient maps;
- each extra sensor s adds g_s dF_s/dq from its own compiled graph (:class:`SensorBank`);
- the AIC's action adds the same terms' (dy/dmu)' dF/dy: the paper's chain rule, with
  dy_s/du taken as dy_s/dmu (the identity for an encoder, the Jacobian for a camera).

Because F is a sum of terms, a gate is a precision scale given at run time: excluding a
sensor (g = 0) or learning its precision (0 < g <= 1) needs no re-compile.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from factorgraph_ai import DataError, DimensionError
from factorgraph_ai.values import finite_array

from .sensors import ObservabilityError, Sensor, SensorBank, SensorError

#: the name the joint position sensors go by in gates, faults and residuals
ENCODER = "encoder"


class MultiSensor:
    """Mixin: ``read(**readings)``, ``exclude``, ``set_precision_scale``, ``sensor_residuals``.

    Its host is a :class:`~._controller.Controller` subclass (the AIC, the u-AIC); the names
    below are the interface the mixin reads from it, declared here (annotations only, so the
    host's definitions are the ones that run) so that the mixin's contract is explicit."""

    bank: SensorBank | None = None
    gate_encoder: np.ndarray
    gate_sensors: np.ndarray
    # -- provided by the host
    n: int
    dt: float
    fe: Any  # the host's compiled FreeEnergy
    sigma: dict[str, np.ndarray]
    _sensor_factor: str
    _tick: Any
    _position_slice: Callable[[], slice]
    _tick_inputs: Callable[[], np.ndarray]
    _add_sensors: Callable[[np.ndarray, np.ndarray], None]
    z: np.ndarray  # the host's packed beliefs (Controller.z)

    def _attach_sensors(self, sensors: Sequence[Sensor]) -> None:
        """Compile the bank and the encoder factor's gradient maps (once, at construction)."""
        if not sensors:
            return
        if getattr(self, "_learners", None) is not None:
            raise SensorError("extra sensors and learn_precision=... do not combine; use the gates' learning")
        self.bank = SensorBank(sensors, self.n, reserved=(ENCODER, "y_q", "y_dq"))
        maps = self.fe.maps.gradient_maps([self._sensor_factor])
        pos, y_q = self._position_slice(), self.fe.layout.w_slices["y_q"]
        self._encoder_dq = (np.vstack([maps.zz.T, maps.zw.T])[:, pos], maps.z0[pos])
        self._encoder_dy = (np.vstack([maps.wz.T, maps.ww.T])[:, y_q], maps.w0[y_q])

    def _reset_gates(self, shape: tuple[int, ...]) -> None:
        if self.bank is not None:
            self.gate_encoder = np.ones(shape + (self.n,))
            self.gate_sensors = np.ones(shape + (len(self.bank.names),))

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """The sensors this controller reads: the encoders, then the extra ones."""
        return (ENCODER,) + (() if self.bank is None else self.bank.names)

    def read(self, **readings: np.ndarray) -> None:
        """This tick's readings of the extra sensors, e.g. ``read(camera=y)``, before ``step``."""
        if self.bank is None:
            raise SensorError("this controller has no extra sensors; give sensors=[...] to its constructor")
        self.bank.read(readings)

    def _gate(self, sensor: str) -> tuple[np.ndarray, int | None]:
        if self.bank is None or sensor not in self.sensor_names:
            raise SensorError(f"no sensor '{sensor}'; this controller's sensors: {list(self.sensor_names)}")
        if sensor == ENCODER:
            return self.gate_encoder, None
        return self.gate_sensors, self.bank.names.index(sensor)

    def set_precision_scale(self, sensor: str, scale: np.ndarray, joint: int | None = None) -> None:
        """Scale a sensor's precision (0 <= scale <= 1) at run time, per batch row. A scale of 0
        leaves the sensor out, so where that would leave a joint's position unobserved (0 on
        its only sensor) it raises :class:`ObservabilityError` like :meth:`exclude`, the gates
        unchanged."""
        gates, column = self._gate(sensor)
        scale = finite_array(scale, f"set_precision_scale('{sensor}'): scale")
        if np.any(scale < 0.0) or np.any(scale > 1.0):
            raise DataError(
                f"set_precision_scale('{sensor}'): scale must lie in [0, 1] (1: as configured, 0: left "
                f"out), got {np.array2string(scale, precision=4)}"
            )
        if column is not None and joint is not None:
            raise DataError(
                f"set_precision_scale('{sensor}'): this sensor has no joints; drop joint={joint!r}"
            )
        index = (..., column if column is not None else self._joint_index(joint))
        before = gates.copy()
        try:
            gates[index] = scale
        except ValueError:
            per = "batch row" if column is not None else "joint (or batch row)"
            raise DimensionError(
                f"set_precision_scale('{sensor}'): scale has shape {scale.shape}; give a scalar or one "
                f"per {per}, to fit {gates[index].shape}"
            ) from None
        if np.any(
            scale == 0.0
        ):  # 0 leaves the sensor out: the guard of exclude(); a small scale down-weights
            self._keep_observable(
                gates, before, f"scaling '{sensor}' by {np.array2string(scale, precision=4)}"
            )

    def _joint_index(self, joint: Any) -> int | slice:
        """``joint`` (0-based) of the encoders, checked: -1 or True is not a joint."""
        if joint is None:
            return slice(None)
        if isinstance(joint, (bool, np.bool_)) or not isinstance(joint, (int, np.integer)):
            raise DataError(f"joint is {joint!r}; give a joint index 0 to {self.n - 1}, or None for all")
        if not 0 <= int(joint) < self.n:
            raise DataError(f"joint {joint} does not exist; the controller's joints are 0 to {self.n - 1}")
        return int(joint)

    def _keep_observable(self, gates: np.ndarray, before: np.ndarray, what: str) -> None:
        lost = ~self.observable()
        if np.any(lost):
            gates[...] = before
            joints = sorted(set((np.argwhere(lost)[:, -1] + 1).tolist()))
            raise ObservabilityError(
                f"{what} loses the position of joint(s) {joints}; "
                "no sensor left sees them, so the controller must stop rather than drive on its prior "
                "(the gates are unchanged)"
            )

    def exclude(self, sensor: str, joint: int | None = None, rows: np.ndarray | slice = slice(None)) -> None:
        """Leave a sensor (an encoder: one joint, 0-based) out of the given batch rows; raises
        :class:`ObservabilityError` (gates unchanged) when a joint's position would be lost."""
        gates, column = self._gate(sensor)
        before = gates.copy()
        col = column if column is not None else self._joint_index(joint)
        if gates.ndim == 1:
            gates[col] = 0.0
        else:
            gates[rows, col] = 0.0
        lost = ~self.observable()
        if np.any(lost):
            gates[...] = before
            raise ObservabilityError(
                f"leaving out '{sensor}'"
                + ("" if joint is None else f" joint {joint + 1}")
                + f" loses the position of joint(s) {sorted(set((np.argwhere(lost)[:, -1] + 1).tolist()))}; "
                "no sensor left sees them, so the controller must stop rather than drive on its prior"
            )

    def observable(self, tolerance: float = 1e-6) -> np.ndarray:
        """Per joint [..., n]: does the gated sensor information still pin its position down?
        A joint is lost when the information matrix sum_s g_s J_s' Pi_s J_s has a direction
        with (relatively) no information that moves that joint."""
        q = self.z[..., self._position_slice()]
        pi_e = 1.0 / np.asarray(self.sigma["sigma_y0"], dtype=float)
        info = self.bank.information(q, self.gate_sensors) if self.bank is not None else 0.0
        info = info + np.einsum("...n,nm->...nm", self.gate_encoder * pi_e, np.eye(self.n))
        values, vectors = np.linalg.eigh(info)
        blind = values < tolerance * np.max(pi_e)  # [..., n] directions nothing sees
        moved = np.abs(vectors) > 0.1  # [..., joint, direction]
        return ~np.any(moved & blind[..., None, :], axis=-1)

    def _sensor_terms(self, v_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The gates' change to (dF/dq, sum_s (dy_s/dq)' dF/dy_s) at the tick's start ``v_start``."""
        assert self.bank is not None  # the gates, and so this term, exist only with a bank
        (gq, gq0), (gy, gy0) = self._encoder_dq, self._encoder_dy
        off = self.gate_encoder - 1.0
        dq = off * (v_start @ gq + gq0)
        dy = off * (v_start @ gy + gy0)
        q = v_start[..., self._position_slice()]
        for k, (grad_q, grad_y) in enumerate(self.bank.gradients(q)):
            gate = self.gate_sensors[..., k : k + 1]
            dq = dq + gate * grad_q
            dy = dy + gate * grad_y
        return dq, dy

    def sensor_residuals(self) -> dict[str, np.ndarray]:
        """Each sensor's whitened SPE eps' Pi eps of its own factor at this tick's updated beliefs:
        ``encoder`` [..., n] (one per joint), each extra sensor [...]."""
        rw = self._whitened_residual()[..., self.fe.maps.term_rows(self._sensor_factor)]
        out = {ENCODER: rw * rw}
        if self.bank is not None:
            out.update(self.bank.residuals(self.z[..., self._position_slice()]))
        return out

    def _whitened_residual(self) -> np.ndarray:
        """L'r of every term at the beliefs after the last tick (with the sensors' correction)
        and the inputs the tick saw: F = 1/2 |L'r|^2 + const, a factor's rows its own term."""
        wz, ww, wc = self.fe.maps.whitened_maps(None)
        return self.z @ wz + self._tick_inputs() @ ww + wc

    def _correct_for_sensors(self) -> None:
        """After the fused tick: the gates' and extra sensors' terms, taken at the tick's start
        (its v, in the last buffer) as the rest of the tick, added to the new beliefs and command."""
        tick = self._tick
        self._add_sensors(tick.last()[..., : tick.nv], tick.now()[..., : tick.nz])


__all__ = ["MultiSensor", "ENCODER", "ObservabilityError", "SensorError"]
