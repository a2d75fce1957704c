"""The fault experiment's figures, in the paper's style: per sensor its residual against the
threshold (onset and alarms marked) and belief against truth, an AIC column and a u-AIC column;
and the detection delay against the false-alarm rate as the threshold's rate varies."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from factorgraph_ai.files import save_figure

#: the stated false-alarm rates the curve sweeps (per s)
CURVE_RATES = tuple(10.0 ** np.arange(-8, 3))


def _first_fault_row(result: dict, prefix: str) -> int:
    for b, s in enumerate(result["scenarios"]):
        if s["name"].startswith(prefix):
            return b
    return next(b for b, s in enumerate(result["scenarios"]) if s["fault"] is not None)


def draw_residuals(result: dict, path: str | os.PathLike, prefix: str = "bias encoder joint 1") -> Path:
    """Residual / threshold per sensor (log scale, threshold at 1), then belief vs truth."""
    import matplotlib.pyplot as plt

    b = _first_fault_row(result, prefix)
    onset = result["_onset"][b]
    labels = list(result["threshold"]["values"])
    fig, axes = plt.subplots(len(labels) + 1, 2, figsize=(9, 2.0 * (len(labels) + 1)), sharex=True)
    for col, kind in enumerate(("AIC", "u-AIC")):
        tr = result["_runs"][kind]["exclude"].traces
        t = tr["t"]
        for k, name in enumerate(labels):
            ax = axes[k, col]
            ratio = np.maximum(tr["ratio"][:, b, k], 1e-3)
            ax.semilogy(t, ratio, lw=0.8, label=name)
            ax.axhline(1.0, color="k", ls="--", lw=0.8)
            ax.axvline(onset, color="r", lw=0.8)
            alarm = ratio > 1.0
            ax.fill_between(t, 1e-3, ratio.max() * 2, where=alarm, color="orange", alpha=0.25, lw=0)
            ax.set_ylabel(f"{name}\nsum / threshold", fontsize=7)
        ax = axes[-1, col]
        ax.plot(t, tr["q"][:, b, 0], "k", lw=1, label="q1 (truth)")
        ax.plot(t, tr["mu"][:, b, 0], "b--", lw=1, label="mu1 (belief)")
        ax.axvline(onset, color="r", lw=0.8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("joint 1 [rad]", fontsize=7)
        ax.legend(fontsize=6)
        axes[0, col].set_title(f"{kind}: {result['scenarios'][b]['name']}", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)


def delay_curve(result: dict, kind: str) -> list[dict]:
    """Re-threshold the no-recovery run's recorded moving sums at each rate of CURVE_RATES:
    the false alarms per second on the healthy rows and the mean delay on the faulty rows."""
    tr = result["_runs"][kind]["none"].traces
    th = result["threshold"]
    dims = np.array(th["dims"])
    window, dt = th["window_ticks"], float(tr["t"][1] - tr["t"][0])
    sums = tr["ratio"] * np.array(list(th["values"].values()))
    onset = result["_onset"]
    healthy = ~np.isfinite(onset)
    out = []
    for rate in CURVE_RATES:
        alarm = (sums > chi2.isf(rate * dt / dims.size, dims * window)).any(axis=2)
        rising = alarm & ~np.vstack([np.zeros((1, alarm.shape[1]), bool), alarm[:-1]])
        fa = rising[:, healthy].sum() / (healthy.sum() * tr["t"].size * dt)
        delays = []
        for b in np.flatnonzero(~healthy):
            hits = np.flatnonzero(rising[:, b] & (tr["t"] >= onset[b]))
            if hits.size:
                delays.append(tr["t"][hits[0]] - onset[b])
        out.append(
            {
                "rate_per_s": rate,
                "false_alarms_per_s": float(fa),
                "detected": len(delays),
                "detection_delay_s": float(np.mean(delays)) if delays else None,
            }
        )
    return out


def draw_delay_curve(result: dict, path: str | os.PathLike) -> Path:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for kind, style in (("AIC", "r-o"), ("u-AIC", "b-s")):
        pts = [p for p in result["curve"][kind] if p["detection_delay_s"] is not None]
        if not pts:  # an alarm already on at every onset: nothing newly detected at any rate
            ax.text(
                0.05,
                0.05 + 0.07 * (kind == "u-AIC"),
                f"{kind}: no fresh exceedance after any onset at any rate (its alarm is already on)",
                transform=ax.transAxes,
                color=style[0],
                fontsize=7,
            )
        ax.plot(
            [max(p["false_alarms_per_s"], 1e-5) for p in pts],
            [p["detection_delay_s"] for p in pts],
            style,
            ms=3,
            label=kind,
        )
    ax.set_xscale("log")
    ax.set_xlabel("false alarms per second on healthy runs (1e-5: none)")
    ax.set_ylabel("mean detection delay [s]")
    ax.legend()
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)


def draw_window_sweep(result: dict, path: str | os.PathLike) -> Path:
    """False alarms on the healthy runs against the residual rule's window (rules.py)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for kind, style in (("AIC", "r-o"), ("u-AIC", "b-s")):
        pts = result["window_sweep"][kind]
        ax.plot([p["window_ticks"] for p in pts], [p["false_alarms"] for p in pts], style, ms=4, label=kind)
    ax.set_xscale("log")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("window w [ticks of 1 ms]")
    ax.set_ylabel("false alarm events (healthy runs)")
    ax.set_title(f"{result['goal']} goals, {result['plant']} plant", fontsize=9)
    ax.legend()
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)
