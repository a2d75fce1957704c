"""Extra sensors for the AIC and the u-AIC: each one a factor p(y_s | q) = N(h_s(q), Sigma_s).

A sensor's mean h_s is an affine map (``Sensor.affine``) or a nonlinear function with its
Jacobian (``Sensor.nonlinear``, declared through ``fgai.Nonlinear``). The controllers keep
their own compiled graph for the joint sensors; the extra sensors live in a small graph of
their own over the position q, :class:`SensorBank`, compiled once. Its free energy is a sum
of terms, so the belief's gradient is the controller's plus the bank's: the tick adds the
bank's compiled gradient, and nothing here writes a gradient by hand.

>>> import numpy as np
>>> from factorgraph_ai.models import Sensor
>>> camera = Sensor.planar_camera(lengths=(1.0446, 1.0111), variance=4e-6)
>>> camera.dim
2
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

import factorgraph_ai as fgai
from factorgraph_ai import DimensionError, ModelError
from factorgraph_ai.values import finite_array


class SensorError(ModelError):
    """A sensor declaration or a reading that does not fit the controller."""


class ObservabilityError(ModelError):
    """The sensors left in cannot determine a joint's position: the controller must not drive on."""


@dataclass(frozen=True)
class Sensor:
    """One extra sensor: ``name``, output ``dim``, ``variance`` (scalar or per output), and
    either ``matrix`` (+ ``offset``): y = matrix @ q + offset, or ``fn`` / ``jacobian``:
    y = fn(q) with dy/dq = jacobian(q) ([..., dim, n])."""

    name: str
    dim: int
    variance: ArrayLike
    matrix: np.ndarray | None = None
    offset: ArrayLike = 0.0
    fn: Callable[[np.ndarray], np.ndarray] | None = None
    jacobian: Callable[[np.ndarray], np.ndarray] | None = None

    @classmethod
    def affine(cls, name: str, matrix: ArrayLike, variance: ArrayLike, offset: ArrayLike = 0.0) -> Sensor:
        a = np.atleast_2d(np.asarray(matrix, dtype=float))
        return cls(name, a.shape[0], variance, matrix=a, offset=offset)

    @classmethod
    def nonlinear(
        cls,
        name: str,
        fn: Callable[[np.ndarray], np.ndarray],
        jacobian: Callable[[np.ndarray], np.ndarray],
        dim: int,
        variance: ArrayLike,
    ) -> Sensor:
        return cls(name, int(dim), variance, fn=fn, jacobian=jacobian)

    @classmethod
    def planar_camera(cls, lengths: Sequence[float], variance: ArrayLike, name: str = "camera") -> Sensor:
        """A camera seeing a planar 2-link arm's end effector: p = forward kinematics of q."""
        l1, l2 = (float(v) for v in lengths)

        # written into preallocated arrays rather than np.stack'ed: the same products, the same
        # numbers, at a fraction of the per-call cost (the fault runs call these every tick)
        def position(q: np.ndarray) -> np.ndarray:
            q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
            out = np.empty(q.shape[:-1] + (2,))
            out[..., 0] = l1 * np.cos(q1) + l2 * np.cos(q12)
            out[..., 1] = l1 * np.sin(q1) + l2 * np.sin(q12)
            return out

        def jacobian(q: np.ndarray) -> np.ndarray:
            q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
            s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
            out = np.empty(q.shape[:-1] + (2, 2))
            out[..., 0, 0], out[..., 0, 1] = -l1 * s1 - l2 * s12, -l2 * s12
            out[..., 1, 0], out[..., 1, 1] = l1 * c1 + l2 * c12, l2 * c12
            return out

        return cls.nonlinear(name, position, jacobian, 2, variance)

    def mean(self, q: np.ndarray) -> np.ndarray:
        """h_s(q), [..., dim] (what the simulations read before noise)."""
        if self.fn is not None:
            return np.asarray(self.fn(q), dtype=float)
        return q @ np.asarray(self.matrix).T + self.offset


def _declare(g: fgai.FactorGraph, q: fgai.Expr, sensor: Sensor) -> str:
    """One sensor's factor in the bank's graph; returns the factor's name."""
    y = g.observed(sensor.name, sensor.dim)
    if sensor.fn is not None:
        mean: fgai.Expr = fgai.Nonlinear(
            sensor.fn, [q], sensor.jacobian, name=f"h_{sensor.name}", dim=sensor.dim
        )
    else:
        matrix = np.asarray(sensor.matrix, dtype=float)
        if matrix.shape[1] != q.dim:
            raise SensorError(
                f"sensor '{sensor.name}': its matrix has {matrix.shape[1]} columns, the controller has "
                f"{q.dim} joints; give a {sensor.dim} x {q.dim} matrix"
            )
        mean = matrix @ q + sensor.offset
    name = f"p({sensor.name}|q)"
    g.gaussian(y, mean=mean, variance=sensor.variance, name=name)
    return name


class SensorBank:
    """The extra sensors of a controller as one compiled graph per sensor (so each can be
    gated on its own) over the joint positions q [n]."""

    def __init__(self, sensors: Sequence[Sensor], n_joints: int, reserved: Sequence[str] = ()) -> None:
        names = [s.name for s in sensors]
        clash = sorted(set(names) & set(reserved)) or sorted({n for n in names if names.count(n) > 1})
        if clash:
            raise SensorError(f"sensor names must be unique and not {list(reserved)}; got {clash} twice")
        odd = [n for n in names if not n.isidentifier()]
        if odd:
            raise SensorError(
                f"sensor names are read(...)'s keywords, so identifiers; rename {odd} (e.g. 'q_sum')"
            )
        self.sensors = tuple(sensors)
        self.n = int(n_joints)
        self.names = tuple(names)
        self._fe = []
        for sensor in self.sensors:
            g = fgai.FactorGraph(f"sensor {sensor.name}")
            factor = _declare(g, g.latent("q", self.n), sensor)
            self._fe.append((g.compile(), factor))
        # each sensor's precision, formed once (its variance is compiled into its graph here
        # too): the ticks read it several times each (gradients, residuals, information)
        self._diagonal = tuple(_diagonal_precision(s) for s in self.sensors)
        self._precision = tuple(_precision(s) for s in self.sensors)
        self.readings: dict[str, np.ndarray] = {}

    def read(self, readings: dict) -> None:
        unknown = sorted(set(readings) - set(self.names))
        if unknown:
            raise SensorError(
                f"no sensor named {unknown}; this controller's extra sensors: {list(self.names)}"
            )
        for sensor in self.sensors:
            if sensor.name in readings:
                # refused here, before any tick: a NaN reading must not reach the beliefs
                y = finite_array(readings[sensor.name], f"reading '{sensor.name}'")
                if y.ndim == 0 or y.shape[-1] != sensor.dim:
                    raise DimensionError(
                        f"reading '{sensor.name}' has shape {y.shape}; it needs [..., {sensor.dim}]"
                    )
                self.readings[sensor.name] = y

    def _reading(self, name: str) -> np.ndarray:
        if name not in self.readings:
            raise SensorError(
                f"no reading for sensor '{name}': call controller.read({name}=...) before step()"
            )
        return self.readings[name]

    def gradients(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per sensor, from its compiled free energy: (dF_s/dq [..., n], (dy_s/dq)' dF_s/dy_s [..., n])."""
        out = []
        for sensor, (fe, _), diagonal in zip(self.sensors, self._fe, self._diagonal):
            y = self._reading(sensor.name)
            fast = self._nonlinear_gradients(sensor, q, y, diagonal)
            if fast is not None:
                out.append(fast)
                continue
            grad = fe.gradient({"q": q}, {sensor.name: y}, wrt=["q", sensor.name])
            jac = self.jacobian(sensor, q)
            out.append((grad["q"], np.einsum("...dn,...d->...n", jac, grad[sensor.name])))
        return out

    @staticmethod
    def _nonlinear_gradients(
        sensor: Sensor, q: np.ndarray, y: np.ndarray, precision: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The compiled gradient's own steps for a nonlinear sensor with a diagonal precision, at
        one evaluation of h_s and its Jacobian: e = (y - h_s(q)) pi (the compiled residual times
        the precision, whose zero entries add nothing), dF/dq = e' (-J), (dy/dq)' dF/dy = J' e:
        the same products in the same order, so the same numbers. None (the compiled graph
        answers, with its own errors) for other sensors or a non-finite result; ``precision``:
        the sensor's :func:`_diagonal_precision`."""
        if sensor.fn is None or sensor.jacobian is None or precision is None:
            return None
        jac = np.asarray(sensor.jacobian(q), dtype=float)
        e = (y - np.asarray(sensor.fn(q), dtype=float)) * precision
        grad_q = np.einsum("...m,...mn->...n", e, -jac)
        grad_y = np.einsum("...dn,...d->...n", jac, e)
        if not (np.all(np.isfinite(grad_q)) and np.all(np.isfinite(grad_y))):
            return None
        return grad_q, grad_y

    @staticmethod
    def jacobian(sensor: Sensor, q: np.ndarray) -> np.ndarray:
        """dy_s/dq [..., dim, n]: the sensor's Jacobian (the chain rule's dy/dmu)."""
        if sensor.jacobian is not None:
            return np.asarray(sensor.jacobian(q), dtype=float)
        matrix = np.asarray(sensor.matrix, dtype=float)  # no jacobian: an affine sensor
        return np.broadcast_to(matrix, q.shape[:-1] + matrix.shape)

    def residuals(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Each sensor's whitened SPE eps' Pi eps at beliefs q [..., n]: its own term of F."""
        out = {}
        for sensor, (fe, factor), precision in zip(self.sensors, self._fe, self._diagonal):
            y = self._reading(sensor.name)
            if sensor.fn is not None and precision is not None:  # the compiled term's own steps
                r = y - np.asarray(sensor.fn(q), dtype=float)
                out[sensor.name] = np.sum((r * precision) * r, axis=-1)
                continue
            z, w = fe.pack_beliefs({"q": q})[0], fe.pack_data({sensor.name: y})[0]
            out[sensor.name] = fe.term_quadratic(factor, z, w)
        return out

    def information(self, q: np.ndarray, gates: np.ndarray) -> np.ndarray:
        """sum_s gate_s J_s' Pi_s J_s [..., n, n]: what the extra sensors tell about q."""
        total = np.zeros(q.shape[:-1] + (self.n, self.n))
        for k, (sensor, precision) in enumerate(zip(self.sensors, self._precision)):
            jac = self.jacobian(sensor, q)
            total += gates[..., k, None, None] * np.einsum("...dn,de,...em->...nm", jac, precision, jac)
        return total


def _diagonal_precision(sensor: Sensor) -> np.ndarray | None:
    """1 / variance per output [dim] (the compiled factor's diagonal precision), or None for a
    full covariance. The compiled residual r = y - h(q) times it adds only exact zeros beside
    these products, so the fast paths above give the compiled graph's numbers bit for bit."""
    variance = np.asarray(sensor.variance, dtype=float)
    if variance.ndim > 1:
        return None
    return 1.0 / np.broadcast_to(variance, (sensor.dim,))


def _precision(sensor: Sensor) -> np.ndarray:
    """The sensor's precision matrix [dim, dim]: from a scalar, per-output or full variance."""
    variance = np.asarray(sensor.variance, dtype=float)
    if variance.ndim == 2:
        return np.linalg.inv(variance)
    return np.diag(1.0 / np.broadcast_to(variance, (sensor.dim,)))
