"""One figure per study of :mod:`~factorgraph_ai.sims.panda.feedforward`,
:mod:`~factorgraph_ai.sims.panda.disturbance` and :mod:`~factorgraph_ai.sims.panda.studies`,
drawn from the study's JSON-able result (so a saved result can be drawn again).
Each function takes the result and a path and returns the path."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from factorgraph_ai.files import save_figure

__all__ = ["STUDY_FIGURES", "draw_study"]


def _figure(columns: int = 1, width: float = 5.5) -> tuple[Any, list]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * columns, 3.6), dpi=110, layout="constrained")
    return fig, [fig.add_subplot(1, columns, k + 1) for k in range(columns)]


def _bars(ax: Any, labels: list[str], values: list[float], ylabel: str, log: bool = False) -> None:
    ax.bar(range(len(values)), values, color="C0")
    ax.set_xticks(range(len(values)), labels, rotation=35, ha="right", fontsize=7)
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")


def draw_feedforward(result: dict, path: str | os.PathLike) -> Path:
    """Tracking RMSE against sigma_ol, the plain u-AIC and the two single runs as lines."""
    fig, (ax,) = _figure()
    ax.loglog(result["sigma_ol"], result["tracking_rmse"], "o-", label="u-AIC + f_ol(q_ref)")
    lines = (
        ("uaic_tracking_rmse", "plain u-AIC", "k"),
        ("full_feedback_tracking_rmse", "full feedback + f_ol (sigma_ol = sigma_u)", "C2"),
        ("belief_feedforward_tracking_rmse", "f_ol(mu_x) (sigma_ol = sigma_u)", "C3"),
    )
    for key, label, color in lines:
        ax.axhline(result[key], color=color, ls="--" if color != "k" else "-", lw=1.2, label=label)
    ax.axvline(result["sigma_u"], color="0.6", ls=":", lw=1)
    ax.set_xlabel("sigma_ol (sigma_u = 1)")
    ax.set_ylabel("joint-1 tracking RMSE, t >= 4 s [rad]")
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def draw_two_metric_bars(result: dict, path: str | os.PathLike, first: str, second: str) -> Path:
    """Two bar charts of ``result["rows"]``: ``first`` and ``second`` per row."""
    fig, axes = _figure(2, 4.5)
    labels = list(result["rows"])
    for ax, key in zip(axes, (first, second)):
        _bars(ax, labels, [result["rows"][n][key] for n in labels], key, log=True)
    return save_figure(fig, path)


def draw_integral(result: dict, path: str | os.PathLike) -> Path:
    fig, (a, b) = _figure(2, 4.0)
    a.semilogx(result["Ki"], result["t_s"], "o-")
    a.set_xlabel("Ki")
    a.set_ylabel("t_s after the release [s]")
    b.loglog(result["Ki"], result["e_ss"], "o-")
    b.set_xlabel("Ki")
    b.set_ylabel("joint-3 final error [rad]")
    return save_figure(fig, path)


def draw_initial_conditions(result: dict, path: str | os.PathLike) -> Path:
    fig, (ax,) = _figure()
    for k, (title, values) in enumerate(result["rmse"].items()):
        ax.semilogy(np.full(len(values), k) + np.linspace(-0.1, 0.1, len(values)), values, "o", label=title)
    ax.set_xticks(range(len(result["rmse"])), list(result["rmse"]))
    ax.set_ylabel("joint-1 tracking RMSE, t >= 4 s [rad]")
    ax.set_title(f"{result['starts']} starts off the reference", fontsize=9)
    return save_figure(fig, path)


def draw_jerk(result: dict, path: str | os.PathLike) -> Path:
    fig, (a, b) = _figure(2, 4.5)
    labels = list(result["rows"])
    _bars(a, labels, [result["rows"][n]["rms_jerk"] for n in labels], "rms jerk [N m/s]")
    jerk = [row["rms_jerk"] for row in result["smoothing"]]
    b.loglog(result["smoothing_sigma_p"], jerk, "o-", label="u-AIC + smoothing")
    b.axhline(result["rows"]["u-AIC, default noise"]["rms_jerk"], color="k", lw=1, label="plain u-AIC")
    b.axhline(result["rows"]["AIC, default noise"]["rms_jerk"], color="C1", lw=1, label="AIC")
    b.set_xlabel("smoothing variance sigma_p")
    b.set_ylabel("rms jerk [N m/s]")
    b.legend(fontsize=7)
    return save_figure(fig, path)


STUDY_FIGURES = {
    "feedforward": draw_feedforward,
    "disturbance": lambda r, p: draw_two_metric_bars(r, p, "tracking_rmse", "overshoot_rad"),
    "aic-tuning": lambda r, p: draw_two_metric_bars(r, p, "overshoot_rad", "tracking_rmse"),
    "integral": draw_integral,
    "initial-conditions": draw_initial_conditions,
    "observability": lambda r, p: draw_two_metric_bars(r, p, "tracking_rmse", "overshoot_rad"),
    "jerk": draw_jerk,
}


def draw_study(name: str, result: dict, path: str | os.PathLike) -> Path:
    """The figure of study ``name`` (a key of :data:`STUDY_FIGURES`)."""
    return STUDY_FIGURES[name](result, path)
