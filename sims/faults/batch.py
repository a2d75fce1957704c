"""Several fault runs in one controller batch: each run (a *part*: its scenarios, recovery and
goal schedule) keeps its own plants, noise streams, fault injector and supervisor, and sees
its block of the shared controller's rows through a :class:`RowView`; the plants of all the
parts step side by side as one :class:`StackedPlant`.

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


class RowView:
    """Rows ``start:stop`` of a shared controller (with extra sensors), as the fault loop uses a
    controller of its own: ``mu``, the gates, ``exclude``, ``set_precision_scale`` and
    ``observable``, each on these rows only, so that no other part's rows (a learning run's
    faded sensors, another run's exclusions) change what happens here."""

    def __init__(self, controller: Any, start: int, stop: int) -> None:
        self.c, self.start, self.stop = controller, int(start), int(stop)
        self.rows = slice(self.start, self.stop)
        self.bank = controller.bank
        self.uses_velocity_reference = controller.uses_velocity_reference

    @property
    def mu(self) -> np.ndarray:
        return self.c.mu[self.rows]

    @property
    def gate_encoder(self) -> np.ndarray:
        return self.c.gate_encoder[self.rows]

    @property
    def gate_sensors(self) -> np.ndarray:
        return self.c.gate_sensors[self.rows]

    def observable(self) -> np.ndarray:
        """Per row of this block and joint: is the joint's position still seen (the controller's)."""
        return self.c.observable()[self.rows]

    def _gates(self, sensor: str, joint: int | None) -> tuple[np.ndarray, int | slice]:
        if sensor == ENCODER:
            return self.c.gate_encoder, slice(None) if joint is None else int(joint)
        if joint is not None:
            raise ValueError(f"sensor '{sensor}' has no joints; drop joint={joint!r}")
        return self.c.gate_sensors, self.bank.names.index(sensor)

    def _set(self, sensor: str, joint: int | None, rows: Any, value: Any, what: str) -> None:
        """Gates of ``rows`` (of this block) to ``value``; a lost joint position in these rows
        restores them and raises ObservabilityError, as the controller's own methods do."""
        gates, column = self._gates(sensor, joint)
        index = np.arange(self.start, self.stop)[rows]
        before = gates[index, column].copy()
        gates[index, column] = value
        if np.any(np.asarray(value) == 0.0):
            lost = ~self.c.observable()[index]
            if np.any(lost):
                gates[index, column] = before
                joints = sorted(set((np.argwhere(lost)[:, -1] + 1).tolist()))
                raise ObservabilityError(
                    f"{what} loses the position of joint(s) {joints}; no sensor left sees them, so the "
                    "controller must stop rather than drive on its prior (the gates are unchanged)"
                )

    def exclude(self, sensor: str, joint: int | None = None, rows: Any = slice(None)) -> None:
        """Leave a sensor out of ``rows`` of this block (ObservabilityError: gates unchanged)."""
        where = "" if joint is None else f" joint {joint + 1}"
        self._set(sensor, joint, rows, 0.0, f"leaving out '{sensor}'{where}")

    def set_precision_scale(self, sensor: str, scale: np.ndarray, joint: int | None = None) -> None:
        """Scale a sensor's precision on this block's rows (``scale`` [rows] or [rows, n])."""
        self._set(sensor, joint, slice(None), np.asarray(scale, dtype=float), f"scaling '{sensor}'")


class StackedPlant:
    """The plants of several parts stepped side by side: ``q``, ``dq``, ``sense()`` stacked by
    rows, ``step(u, blocked)`` split back (each plant keeps its own noise stream)."""

    def __init__(self, plants: Sequence[Any]) -> None:
        self.plants = list(plants)
        sizes = [np.shape(p.q)[0] for p in self.plants]
        self.bounds = np.cumsum([0] + sizes)

    def _blocks(self) -> list[slice]:
        return [slice(a, b) for a, b in zip(self.bounds[:-1], self.bounds[1:])]

    @property
    def q(self) -> np.ndarray:
        return np.concatenate([p.q for p in self.plants])

    @property
    def dq(self) -> np.ndarray:
        return np.concatenate([p.dq for p in self.plants])

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        readings = [p.sense() for p in self.plants]
        return np.concatenate([r[0] for r in readings]), np.concatenate([r[1] for r in readings])

    def step(self, u: np.ndarray, blocked: np.ndarray | None = None) -> None:
        for plant, rows in zip(self.plants, self._blocks()):
            plant.step(u[rows], None if blocked is None else blocked[rows])


__all__ = ["RowView", "StackedPlant"]
