"""Several fault runs in one controller batch: each run (a *part*: its scenarios, recovery and
goal schedule) keeps its own plants, noise streams and fault injector, and sets the gates of
its own rows only (:class:`Gates`); the plants of all the parts step side by side as one
:class:`StackedPlant`.

The controllers compute every row on its own (the tick kernel runs row by row, the sensor
terms are per-row products), so a part's numbers are those of the same run in a batch of its
own, while the ticks' fixed costs are paid once for all the parts (loop.py's
:func:`~.loop.run_batches`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from factorgraph_ai.models import ENCODER, ObservabilityError


class Gates:
    """The sensor gates of a controller with extra sensors, set on given rows only: exclusion
    and precision scales checked for a lost joint position on those rows alone, so that no
    other run's rows (a learning run's faded sensors, another run's exclusions) change what
    happens here, as they could not when each run had a batch of its own."""

    #: the controller's own tolerance of ``observable()`` (its default)
    TOLERANCE = 1e-6

    def __init__(self, controller: Any) -> None:
        self.c = controller
        self.pi_encoder = 1.0 / np.asarray(controller.sigma["sigma_y0"], dtype=float)

    def _gates(self, sensor: str, joint: int | None) -> tuple[np.ndarray, int | slice]:
        if sensor == ENCODER:
            return self.c.gate_encoder, slice(None) if joint is None else int(joint)
        if joint is not None:
            raise ValueError(f"sensor '{sensor}' has no joints; drop joint={joint!r}")
        return self.c.gate_sensors, self.c.bank.names.index(sensor)

    def observable(self, rows: np.ndarray) -> np.ndarray:
        """Per row of ``rows`` and joint: is the joint's position still seen? The controller's
        ``observable()`` on these rows alone (each row's eigen-decomposition is its own). Where
        every encoder's gated precision is at least twice the tolerance, the information matrix
        (the encoders' diagonal plus the extra sensors' positive semi-definite terms) has no
        direction below it, so those rows are observable without one; of the others, those whose
        matrix provably has no eigenvalue near the tolerance (:func:`surely_definite`) too."""
        floor = 2.0 * self.TOLERANCE * np.max(self.pi_encoder)
        seen = np.min(self.c.gate_encoder[rows] * self.pi_encoder, axis=-1) >= floor
        out = np.ones((len(rows), self.c.n), bool)
        if not seen.all():
            unseen = np.asarray(rows)[~seen]
            info = self._information(unseen)
            doubt = ~surely_definite(info, self.TOLERANCE * np.max(self.pi_encoder))
            if doubt.any():
                where = np.flatnonzero(~seen)[doubt]
                out[where] = self._seen_joints(info[doubt])
        return out

    def _information(self, rows: np.ndarray) -> np.ndarray:
        """The gated information matrix sum_s g_s J_s' Pi_s J_s (encoders included) of ``rows``."""
        c, pi_e = self.c, self.pi_encoder
        info = c.bank.information(c.mu[rows], c.gate_sensors[rows])
        return info + np.einsum("...n,nm->...nm", c.gate_encoder[rows] * pi_e, np.eye(c.n))

    def _seen_joints(self, info: np.ndarray) -> np.ndarray:
        """MultiSensor.observable's test: no direction of ``info`` without information that moves
        a joint."""
        values, vectors = np.linalg.eigh(info)
        blind = values < self.TOLERANCE * np.max(self.pi_encoder)
        return ~np.any((np.abs(vectors) > 0.1) & blind[..., None, :], axis=-1)

    def _observable(self, rows: np.ndarray) -> np.ndarray:
        """MultiSensor.observable's test on ``rows`` (always by the eigen-decomposition)."""
        return self._seen_joints(self._information(rows))

    def _set(self, sensor: str, joint: int | None, rows: np.ndarray, value: Any, what: str) -> None:
        """Gates of ``rows`` to ``value``; a lost joint position in these rows restores them and
        raises ObservabilityError, as the controller's own methods do."""
        gates, column = self._gates(sensor, joint)
        if not np.any(np.asarray(value) == 0.0):  # no gate closes: nothing to check or restore
            gates[rows, column] = value
            return
        before = gates[rows, column].copy()
        gates[rows, column] = value
        lost = ~self._observable(rows)
        if np.any(lost):
            gates[rows, column] = before
            joints = sorted(set((np.argwhere(lost)[:, -1] + 1).tolist()))
            raise ObservabilityError(
                f"{what} loses the position of joint(s) {joints}; no sensor left sees them, so the "
                "controller must stop rather than drive on its prior (the gates are unchanged)"
            )

    def exclude(self, sensor: str, joint: int | None = None, rows: np.ndarray | None = None) -> None:
        """Leave a sensor (an encoder: one joint, 0-based) out of ``rows`` (ObservabilityError:
        the gates unchanged)."""
        where = "" if joint is None else f" joint {joint + 1}"
        self._set(sensor, joint, self._rows(rows), 0.0, f"leaving out '{sensor}'{where}")

    def set_precision_scale(
        self, sensor: str, scale: Any, joint: int | None = None, rows: np.ndarray | None = None
    ) -> None:
        """Scale a sensor's precision on ``rows`` (``scale`` broadcast to [rows] or [rows, n])."""
        self._set(sensor, joint, self._rows(rows), np.asarray(scale, dtype=float), f"scaling '{sensor}'")

    def _rows(self, rows: np.ndarray | None) -> np.ndarray:
        return np.arange(self.c.gate_encoder.shape[0]) if rows is None else np.asarray(rows)


#: how far beyond rounding the bound of :func:`surely_definite` must clear the tolerance
_MARGIN = 2.0


def surely_definite(info: np.ndarray, tolerance: float) -> np.ndarray:
    """Per matrix of ``info`` [..., n, n] (symmetric, its lower triangle read as eigh reads it):
    True where its smallest eigenvalue is provably at least twice ``tolerance``, so that the
    eigen-decomposition's test (an eigenvalue below ``tolerance``) cannot find a blind
    direction: LAPACK's eigenvalues are within a few n eps ||A|| of the exact ones, far inside
    the margin (``accurate`` below). 2 x 2 matrices (the 2-DOF arm) row by row, by
    lambda_min = det / lambda_max >= det / trace (both eigenvalues positive when det and trace
    are), det taken with its rounding error off; larger ones (the Panda) all at once, by a
    Cholesky factorisation of info - 2 tolerance I, which completes only if that matrix is
    positive definite up to n eps ||A||. False: the eigen-decomposition decides."""
    trace = np.trace(info, axis1=-2, axis2=-1)
    # the eigen-decomposition's own error (~n eps ||A|| <= n eps trace) far below the tolerance
    accurate = (trace > 0.0) & (trace * 1e-9 < tolerance)
    if info.shape[-2:] == (2, 2):
        a, c, d = info[..., 0, 0], info[..., 1, 0], info[..., 1, 1]
        det = a * d - c * c - 8.0 * np.finfo(float).eps * (np.abs(a * d) + c * c)
        return accurate & (det > 0.0) & (det >= _MARGIN * tolerance * trace * (1.0 + 1e-9))
    sure = np.zeros(info.shape[:-2], bool)
    if not accurate.all():
        return sure
    try:
        np.linalg.cholesky(info - _MARGIN * tolerance * (1.0 + 1e-9) * np.eye(info.shape[-1]))
    except np.linalg.LinAlgError:  # some matrix is not (or hardly) definite: eigh decides
        return sure
    return ~sure


class StackedPlant:
    """The plants of several parts stepped side by side: ``q``, ``dq``, ``sense()`` stacked by
    rows, ``step(u, blocked)`` split back (each plant keeps its own noise stream)."""

    def __init__(self, plants: Sequence[Any]) -> None:
        self.plants = list(plants)
        sizes = [np.shape(p.q)[0] for p in self.plants]
        self.bounds = np.cumsum([0] + sizes)
        self.batch, self.dt = int(self.bounds[-1]), float(self.plants[0].dt)
        self._q: np.ndarray | None = None
        self._dq: np.ndarray | None = None

    def _blocks(self) -> list[slice]:
        return [slice(a, b) for a, b in zip(self.bounds[:-1], self.bounds[1:])]

    @property
    def q(self) -> np.ndarray:
        """The plants' q stacked, once per tick (a step changes it; callers copy to keep it)."""
        if self._q is None:
            self._q = np.concatenate([p.q for p in self.plants])
        return self._q

    @property
    def dq(self) -> np.ndarray:
        if self._dq is None:
            self._dq = np.concatenate([p.dq for p in self.plants])
        return self._dq

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        readings = [p.sense() for p in self.plants]
        return np.concatenate([r[0] for r in readings]), np.concatenate([r[1] for r in readings])

    def step(self, u: np.ndarray, blocked: np.ndarray | None = None) -> None:
        for plant, rows in zip(self.plants, self._blocks()):
            plant.step(u[rows], None if blocked is None else blocked[rows])
        self._q = self._dq = None

    @property
    def time(self) -> float:
        return float(self.plants[0].time)

    def contacts(self) -> np.ndarray:
        return np.concatenate([np.atleast_1d(p.contacts()) for p in self.plants])

    def check_health(self) -> None:
        for plant in self.plants:
            plant.check_health()


__all__ = ["Gates", "StackedPlant", "surely_definite"]
