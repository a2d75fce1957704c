"""The fault experiment's figures, in the paper's style: per sensor its residual against the
threshold (onset and alarms marked) and belief against truth, an AIC column and a u-AIC column;
and the detection delay against the false-alarm rate as the threshold's rate varies."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from factorgraph_ai.files import save_figure

from ..figure_style import controller_color, styled

#: the stated false-alarm rates the curve sweeps (per s)
CURVE_RATES = tuple(10.0 ** np.arange(-8, 3))


def _first_fault_row(result: dict, prefix: str) -> int:
    for b, s in enumerate(result["scenarios"]):
        if s["name"].startswith(prefix):
            return b
    return next(b for b, s in enumerate(result["scenarios"]) if s["fault"] is not None)


def _figure(rows: int, cols: int, width: float, height: float, sharex: bool = True) -> tuple:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=120)
    return fig, fig.subplots(rows, cols, sharex=sharex, squeeze=False)


def _residual_key(ax: object) -> None:
    """The marks of a residual panel, named once: threshold, onset, alarm shading."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [
        Line2D([], [], color="k", ls="--", lw=0.8, label="threshold (ratio 1)"),
        Line2D([], [], color="tab:red", lw=0.8, label="fault onset"),
        Patch(color="orange", alpha=0.25, label="alarm: residual above threshold"),
    ]
    ax.legend(handles=handles, loc="upper left", framealpha=0.9)  # type: ignore[attr-defined]


@styled
def draw_residuals(result: dict, path: str | os.PathLike, prefix: str = "bias encoder joint 1") -> Path:
    """Residual / threshold per sensor (log scale, threshold at 1), then belief vs truth."""
    from matplotlib.ticker import NullLocator

    b = _first_fault_row(result, prefix)
    onset = result["_onset"][b]
    labels = list(result["threshold"]["values"])
    fig, axes = _figure(len(labels) + 1, 2, 10, 2.2 * (len(labels) + 1))
    for col, kind in enumerate(("AIC", "u-AIC")):
        tr = result["_runs"][kind]["exclude"].traces
        t = tr["t"]
        for k, name in enumerate(labels):
            ax = axes[k, col]
            ratio = np.maximum(tr["ratio"][:, b, k], 1e-3)
            ax.semilogy(t, ratio, lw=0.8, color=controller_color(kind))
            ax.yaxis.set_minor_locator(NullLocator())  # a decade's 8 minor ticks: 40 % of the drawing
            ax.axhline(1.0, color="k", ls="--", lw=0.8)
            ax.axvline(onset, color="tab:red", lw=0.8)
            alarm = ratio > 1.0
            ax.fill_between(t, 1e-3, ratio.max() * 2, where=alarm, color="orange", alpha=0.25, lw=0)
            ax.set_ylabel("residual / threshold [-]")
            ax.text(0.99, 0.04, name, transform=ax.transAxes, ha="right", va="bottom", fontsize=9)
        ax = axes[-1, col]
        ax.plot(t, tr["q"][:, b, 0], "k", lw=1, label=r"position $q_1$ (truth)")
        ax.plot(t, tr["mu"][:, b, 0], "--", color=controller_color(kind), lw=1, label=r"belief $\mu_1$")
        ax.axvline(onset, color="tab:red", lw=0.8)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("joint 1 [rad]")
        ax.legend(loc="lower right")
        axes[0, col].set_title(f"{kind}: {result['scenarios'][b]['name']}")
    _residual_key(axes[0, 0])
    fig.suptitle("Sensor residuals against their chi-square thresholds, and the belief of joint 1")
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


@styled
def draw_delay_curve(result: dict, path: str | os.PathLike) -> Path:
    """Mean detection delay against the false alarms on healthy runs, as the threshold's rate varies."""
    from matplotlib.ticker import NullFormatter

    fig, axes = _figure(1, 1, 5.5, 3.8, sharex=False)
    ax = axes[0, 0]
    notes = []
    for kind, marker in (("AIC", "o"), ("u-AIC", "s")):
        pts = [p for p in result["curve"][kind] if p["detection_delay_s"] is not None]
        if not pts:  # an alarm already on at every onset: nothing newly detected at any rate
            notes.append(f"{kind}: no fresh exceedance after any onset (its alarm is already on)")
            continue
        x = [max(p["false_alarms_per_s"], 1e-5) for p in pts]
        ax.plot(
            x,
            [p["detection_delay_s"] for p in pts],
            "-" + marker,
            ms=3,
            color=controller_color(kind),
            label=kind,
        )
    for k, note in enumerate(notes):
        ax.text(0.03, 0.04 + 0.08 * k, note, transform=ax.transAxes, fontsize=8, color="0.3")
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())  # minor labels overlapped ("3x10^-1 4x10^-1")
    ax.set_xlabel("false alarms on healthy runs [1/s] (1e-5: none)")
    ax.set_ylabel("mean detection delay [s]")
    ax.set_title("Detection delay against false-alarm rate")
    if ax.get_lines():
        ax.legend()
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)


@styled
def draw_window_sweep(result: dict, path: str | os.PathLike) -> Path:
    """False alarms on the healthy runs against the residual rule's window (rules.py)."""
    from matplotlib.ticker import NullFormatter

    fig, axes = _figure(1, 1, 5.5, 3.8, sharex=False)
    ax = axes[0, 0]
    for kind, marker in (("AIC", "o"), ("u-AIC", "s")):
        pts = result["window_sweep"][kind]
        ax.plot(
            [p["window_ticks"] for p in pts],
            [p["false_alarms"] for p in pts],
            "-" + marker,
            ms=4,
            color=controller_color(kind),
            label=kind,
        )
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_ylim(bottom=0)
    ax.set_xlabel("residual window w [ticks of 1 ms]")
    ax.set_ylabel("false alarm events on healthy runs [count]")
    ax.set_title(f"False alarms against the window: {result['goal']} goals, {result['plant']} plant")
    ax.legend()
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)
