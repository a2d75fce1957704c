"""The figure helpers the studies share: a figure of one or more panels and bar charts of a
result's rows, in the one figure style (:mod:`factorgraph_ai.sims.figure_style`: linear bars
from zero with their values printed, units from the metric vocabulary, titles). Each study's own
figure lives in its module and is drawn from its JSON-able result (so a saved result can be
drawn again)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from factorgraph_ai.files import save_figure

from ...figure_style import bars as styled_bars
from ...figure_style import styled
from ...metrics import METRICS

__all__ = ["figure", "bars", "two_metric_bars", "metric_label"]


def figure(columns: int = 1, width: float = 5.5) -> tuple[Any, list]:
    """A matplotlib Figure (no pyplot state) of ``columns`` panels side by side, and its axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * columns, 3.6), dpi=110, layout="constrained")
    return fig, [fig.add_subplot(1, columns, k + 1) for k in range(columns)]


def metric_label(key: str) -> str:
    """An axis label for a metric of the vocabulary: its words and its unit, e.g. "overshoot [rad]"."""
    unit = METRICS[key].unit if key in METRICS else "-"
    words = key.removesuffix("_" + unit) if unit else key
    return f"{words.replace('_', ' ')} [{unit}]"


def bars(ax: Any, labels: list[str], values: list[float], ylabel: str, title: str = "") -> None:
    """One bar per label on ``ax``, linear from zero, each value printed on its bar."""
    styled_bars(ax, labels, values, ylabel, title)


@styled
def two_metric_bars(result: dict, path: str | os.PathLike, first: str, second: str, title: str = "") -> Path:
    """Two bar charts of ``result["rows"]``: ``first`` and ``second`` per row."""
    fig, axes = figure(2, 4.8)
    labels = list(result["rows"])
    for ax, key in zip(axes, (first, second)):
        label = metric_label(key)
        bars(ax, labels, [result["rows"][n][key] for n in labels], label, label.split(" [")[0])
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)
