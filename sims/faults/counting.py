"""Counting a fault run: false alarms, detection, isolation, wrong exclusions, per controller.

- **false alarms**: alarm events (rising edges) on the healthy rows; **alarm_time_fraction**:
  the share of the healthy rows' ticks with an alarm on (the AIC's biased belief keeps one on).
- **detected**: an alarm after the onset: a fresh exceedance at or after it, or, for a row
  whose alarm is already on at the onset, an alarm-time fraction after the onset above the
  same controller's healthy alarm-time fraction (the fault adds alarm time it would not have).
- **isolated**: detected, and the supervisor's confirmed blame (supervisor.py) is the faulty
  sensor, confirmed at or after the onset. isolated <= detected <= injected by construction.
- **wrong_exclusions**: exclusions of a sensor that is not the faulty one, or before the onset
  (on a healthy row every exclusion is wrong).
"""

from __future__ import annotations

import numpy as np

from .supervisor import RULES, Supervisor


def healthy_alarm_fraction(sup: Supervisor, faulty: np.ndarray) -> float:
    healthy = ~faulty
    if not healthy.any() or sup.ticks == 0:
        return float("nan")
    return float(sup.alarm_ticks[healthy].sum() / (healthy.sum() * sup.ticks))


def detected_rows(sup: Supervisor, faulty: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(detected, fresh): which faulty rows count as detected, and which by a fresh exceedance."""
    fresh = faulty & np.isfinite(sup.detected_at)
    after = sup.alarm_ticks_after / np.maximum(sup.ticks_after, 1)
    base = healthy_alarm_fraction(sup, faulty)
    held = faulty & sup.on_at_onset & ~fresh & (after > (0.0 if np.isnan(base) else base))
    return fresh | held, fresh


def isolated_rows(sup: Supervisor, detected: np.ndarray, truth: np.ndarray, onset: np.ndarray) -> np.ndarray:
    return detected & (sup.blamed == truth) & (truth >= 0) & (sup.isolated_at >= onset)


def wrong_exclusions(sup: Supervisor, truth: np.ndarray, onset: np.ndarray) -> np.ndarray:
    """Rows that left a healthy sensor out: the one still out, or one put back in (revised)."""
    out = sup.excluded >= 0
    wrong = out & ((truth < 0) | (sup.excluded != truth) | (sup.excluded_at < onset))
    return wrong | ((sup.revised >= 0) & (sup.revised != truth))


def counts(sup: Supervisor, truth: np.ndarray, onset: np.ndarray) -> dict:
    """The counts of one exclusion run (see the module docstring)."""
    faulty = truth >= 0
    detected, fresh = detected_rows(sup, faulty)
    isolated = isolated_rows(sup, detected, truth, onset)
    delays = (sup.detected_at - onset)[fresh]
    by = {rule: int(np.sum(isolated & (sup.blamed_rule == k))) for k, rule in enumerate(RULES)}
    return {
        "false_alarms": int(sup.alarms[~faulty].sum()),
        "alarm_time_fraction": healthy_alarm_fraction(sup, faulty),
        "injected": int(faulty.sum()),
        "detected": int(detected.sum()),
        "isolated": int(isolated.sum()),
        "isolated_by": by,
        "wrong_exclusions": int(wrong_exclusions(sup, truth, onset).sum()),
        "parity_false_alarms": int(sup.parity_alarms[~faulty].sum()),
        "detection_delay_s": float(delays.mean()) if delays.size else float("nan"),
        "_detected": detected,
        "_isolated": isolated,
    }
