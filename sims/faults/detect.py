"""Detection: a moving sum of each sensor's whitened SPE, against a chi-square threshold.

Under a healthy sensor and an unbiased belief, the whitened residual eps' Pi eps of a
d-dimensional sensor is at most chi-square with d degrees of freedom (the belief absorbs part
of each reading, so the residual's covariance is below Sigma: the bound is conservative).
Over a window of w ticks the sum is then at most chi-square with d w degrees of freedom, and
the threshold is its upper quantile at the per-tick false-alarm probability

    p = rate x dt / K        (K statistics checked every tick; a union bound)

for a stated rate of false alarms per second. Nothing is tuned on data: the model (d, dt, K),
the window and the rate fix it, and the AIC and the u-AIC get the same numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from factorgraph_ai import ModelError

#: the default stated false-alarm rate: one alarm per 10^4 s of healthy running
FALSE_ALARM_RATE = 1e-4
#: the default window: 50 ticks (50 ms at 1 kHz)
WINDOW = 50


@dataclass(frozen=True)
class Threshold:
    """Per statistic: its label, dimension d and the threshold on its w-tick moving sum."""

    labels: tuple[str, ...]
    dims: tuple[int, ...]
    window: int
    rate: float
    dt: float

    @property
    def per_tick_probability(self) -> float:
        return self.rate * self.dt / len(self.labels)

    @property
    def values(self) -> np.ndarray:
        return chi2.isf(self.per_tick_probability, np.asarray(self.dims) * self.window)

    def as_dict(self) -> dict:
        return {
            "rule": "moving sum over the window of eps' Pi eps; upper chi-square(d x window) quantile",
            "window_ticks": self.window,
            "dims": list(self.dims),
            "false_alarm_rate_per_s": self.rate,
            "per_tick_probability": self.per_tick_probability,
            "values": dict(zip(self.labels, map(float, self.values))),
        }


def make_threshold(
    labels: Sequence[str],
    dims: Sequence[int],
    dt: float,
    window: int = WINDOW,
    rate: float = FALSE_ALARM_RATE,
) -> Threshold:
    if int(window) < 1:
        raise ModelError(f"the detection window must be at least 1 tick, got {window!r}")
    if not (np.isfinite(rate) and 0.0 < rate * dt < 1.0):
        raise ModelError(f"the false-alarm rate must be > 0 and below one per tick, got {rate!r} per s")
    return Threshold(tuple(labels), tuple(int(d) for d in dims), int(window), float(rate), float(dt))


class MovingSum:
    """The sum of the last ``window`` values of each statistic, [rows, K], updated per tick."""

    def __init__(self, window: int, shape: tuple[int, ...]) -> None:
        self._ring = np.zeros((int(window),) + tuple(shape))
        self._at = 0
        self.total = np.zeros(shape)

    def push(self, values: np.ndarray) -> np.ndarray:
        self.total += values - self._ring[self._at]
        self._ring[self._at] = values
        self._at = (self._at + 1) % self._ring.shape[0]
        return self.total


def isolate(consistency: np.ndarray) -> np.ndarray:
    """The candidate each row blames: the one whose reduced model (that sensor left out) is the
    most consistent, ``consistency`` [candidates, rows] being each reduced model's largest
    normalised statistic (moving sum / threshold) over the sensors it keeps."""
    return np.argmin(consistency, axis=0)
