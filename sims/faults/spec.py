"""Sensor faults: what a user declares (``Fault``), its checks, and their injection into readings.

``Fault("encoder", joint=1, kind="stuck", at=4.0)`` freezes joint 1's encoder at its last
healthy reading from t = 4 s on. Joints are numbered from 1, as in the paper's plots.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from factorgraph_ai import ModelError

#: stuck at the last value, drop-out to zero, a bias step, a drift, a noise burst (sigma x 50),
#: a camera occlusion (the image freezes: the last reading repeats)
KINDS = ("stuck", "dropout", "bias", "drift", "noise", "occlusion")
#: a bias step (rad or m), a drift rate (rad/s or m/s), the noise burst's factor on sigma
DEFAULT_SIZE = {"bias": 0.05, "drift": 0.05, "noise": 50.0}
_FROZEN = ("stuck", "occlusion")


class FaultError(ModelError):
    """A fault that names no sensor of the run, an unknown kind, or an onset outside the run."""


@dataclass(frozen=True)
class Fault:
    """One sensor fault: ``sensor`` ("encoder" or an extra sensor's name), ``joint`` (1-based,
    encoders only), ``kind`` (see KINDS), onset ``at`` (s), ``size`` (bias, drift rate or noise
    factor; None: DEFAULT_SIZE)."""

    sensor: str
    joint: int | None = None
    kind: str = "stuck"
    at: float = 1.0
    size: float | None = None

    @property
    def magnitude(self) -> float:
        return float(DEFAULT_SIZE.get(self.kind, 0.0) if self.size is None else self.size)

    @property
    def label(self) -> str:
        where = self.sensor if self.joint is None else f"{self.sensor} joint {self.joint}"
        return f"{self.kind} {where} at {self.at:.2f} s"


def check_fault(fault: Fault, sensors: Mapping[str, int], n_joints: int, T: float) -> None:
    """Raise :class:`FaultError` naming what is wrong; ``sensors`` maps each name to its dim."""
    if fault.sensor not in sensors:
        raise FaultError(f"fault on unknown sensor '{fault.sensor}'; the sensors here are {sorted(sensors)}")
    if fault.kind not in KINDS:
        raise FaultError(f"unknown fault kind '{fault.kind}'; choose from {', '.join(KINDS)}")
    if fault.sensor == "encoder":
        if fault.kind == "occlusion":
            raise FaultError("an occlusion is a camera fault; an encoder fails 'stuck' instead")
        if fault.joint is None or not 1 <= int(fault.joint) <= n_joints:
            raise FaultError(f"an encoder fault needs joint=1..{n_joints}, got joint={fault.joint!r}")
    elif fault.joint is not None:
        raise FaultError(f"sensor '{fault.sensor}' has no joints; drop joint={fault.joint!r}")
    if fault.size is not None and not (
        isinstance(fault.size, (int, float, np.integer, np.floating)) and np.isfinite(fault.size)
    ):
        raise FaultError(
            f"fault size={fault.size!r} of {fault.kind} is not a finite number; give a finite size"
        )
    if not (np.isfinite(fault.at) and 0.0 < fault.at < T):
        raise FaultError(f"fault onset at={fault.at!r} s is outside the run (0, {T}) s; give 0 < at < T")


class FaultInjector:
    """Applies each batch row's faults to that row's readings, tick by tick (vectorised over rows).

    ``faults[b]`` is row b's list; ``noise_std`` maps each sensor to its noise sigma."""

    def __init__(
        self, faults: Sequence[Sequence[Fault]], noise_std: Mapping[str, float | np.ndarray], seed: int = 0
    ) -> None:
        self.rows = [(b, f) for b, row in enumerate(faults) for f in row]
        self.noise_std = dict(noise_std)
        self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(7919,)))
        self._last: dict[int, np.ndarray] = {}
        self._sigma: dict[int, np.ndarray] = {}
        self._previous: dict[str, np.ndarray] = {}
        self._plan: list | None = None

    def apply(self, t: float, readings: dict[str, np.ndarray]) -> None:
        """Change ``readings`` ([B, dim] per sensor) in place for the faults active at t."""
        previous, self._previous = self._previous, {k: v.copy() for k, v in readings.items()}
        if self._plan is None:  # per fault, once: its onset, row, reading columns and sensor
            self._plan = [
                (index, f.at, b, f, f.sensor, slice(None) if f.joint is None else slice(f.joint - 1, f.joint))
                for index, (b, f) in enumerate(self.rows)
            ]
        for index, at, b, f, sensor, col in self._plan:
            if t < at:
                continue
            y = readings[sensor]
            if index not in self._last:  # the onset: the last healthy reading is the previous tick's
                before = previous.get(sensor, y)
                self._last[index] = before[b, col].copy()
                std = np.broadcast_to(np.asarray(self.noise_std[sensor], dtype=float), y.shape[1:])
                self._sigma[index] = std[col].copy()
            y[b, col] = self._faulty(f, y[b, col], t, self._last[index], self._sigma[index])

    def _faulty(self, f: Fault, y: np.ndarray, t: float, last: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        if f.kind in _FROZEN:
            return last
        if f.kind == "dropout":
            return np.zeros_like(y)
        if f.kind == "bias":
            return y + f.magnitude
        if f.kind == "drift":
            return y + f.magnitude * (t - f.at)
        # noise burst: the reading's own noise sigma becomes magnitude x sigma
        extra = np.sqrt(max(f.magnitude**2 - 1.0, 0.0)) * sigma
        return y + extra * self._rng.standard_normal(y.shape)
