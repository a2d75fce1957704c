"""The residual rules, as declared variants: the same chi-square rule (detect.py) over a window
of w ticks of each sensor's whitened SPE, for both controllers at the same false-alarm rate.

- ``"per-tick"`` (w = 1): each tick's eps' Pi eps against the chi-square(d) quantile, the
  paper-like rule (the authors' code checks the SPE per tick against a bounded-noise threshold).
- ``"moving-sum"`` (w = WINDOW = 50): the sum over the last w ticks against chi-square(d w).

The window sweep re-thresholds a recorded run's per-tick statistics (the no-recovery run: no
decision feeds back into it) at every window of SWEEP_WINDOWS.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from factorgraph_ai import ModelError

from .detect import WINDOW

RULES = {"per-tick": 1, "moving-sum": WINDOW}
SWEEP_WINDOWS = (1, 10, 50, 100, 200, 500)


def rule_window(rule: str) -> int:
    if rule not in RULES:
        raise ModelError(f"unknown residual rule '{rule}'; choose from {', '.join(RULES)}")
    return RULES[rule]


def moving_alarm(stats: np.ndarray, dims: np.ndarray, window: int, rate: float, dt: float) -> np.ndarray:
    """[T, B] alarms of recorded per-tick statistics [T, B, K] under the w-tick rule."""
    total = np.cumsum(stats, axis=0)
    total[window:] = total[window:] - total[:-window]
    threshold = chi2.isf(rate * dt / dims.size, dims * window)
    return (total > threshold).any(axis=2)


def rethreshold(
    stats: np.ndarray, dims: np.ndarray, window: int, rate: float, dt: float, onset: np.ndarray
) -> dict:
    """False alarms (events), alarm-time fraction on the healthy rows and fresh detections
    after the onset on the faulty rows, under the w-tick rule."""
    alarm = moving_alarm(stats, dims, window, rate, dt)
    rising = alarm & ~np.vstack([np.zeros((1, alarm.shape[1]), bool), alarm[:-1]])
    t = np.arange(alarm.shape[0]) * dt
    healthy = ~np.isfinite(onset)
    delays = []
    for b in np.flatnonzero(~healthy):
        hits = np.flatnonzero(rising[:, b] & (t >= onset[b]))
        if hits.size:
            delays.append(t[hits[0]] - onset[b])
    return {
        "window_ticks": int(window),
        "false_alarms": int(rising[:, healthy].sum()),
        "alarm_time_fraction": float(alarm[:, healthy].mean()) if healthy.any() else float("nan"),
        "detected_fresh": len(delays),
        "detection_delay_s": float(np.mean(delays)) if delays else float("nan"),
    }


def window_sweep(
    stats: np.ndarray, dims: np.ndarray, rate: float, dt: float, onset: np.ndarray
) -> list[dict]:
    return [rethreshold(stats, dims, w, rate, dt, onset) for w in SWEEP_WINDOWS]
