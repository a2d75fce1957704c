"""The figure helpers the studies share: a figure of one or more panels and bar charts of a
result's rows. Each study's own figure lives in its module and is drawn from its JSON-able
result (so a saved result can be drawn again)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from factorgraph_ai.files import save_figure

__all__ = ["figure", "bars", "two_metric_bars"]


def figure(columns: int = 1, width: float = 5.5) -> tuple[Any, list]:
    """A matplotlib Figure (no pyplot state) of ``columns`` panels side by side, and its axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * columns, 3.6), dpi=110, layout="constrained")
    return fig, [fig.add_subplot(1, columns, k + 1) for k in range(columns)]


def bars(ax: Any, labels: list[str], values: list[float], ylabel: str, log: bool = False) -> None:
    """One bar per label on ``ax``."""
    ax.bar(range(len(values)), values, color="C0")
    ax.set_xticks(range(len(values)), labels, rotation=35, ha="right", fontsize=7)
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")


def two_metric_bars(result: dict, path: str | os.PathLike, first: str, second: str) -> Path:
    """Two bar charts of ``result["rows"]``: ``first`` and ``second`` per row."""
    fig, axes = figure(2, 4.5)
    labels = list(result["rows"])
    for ax, key in zip(axes, (first, second)):
        bars(ax, labels, [result["rows"][n][key] for n in labels], key, log=True)
    return save_figure(fig, path)
