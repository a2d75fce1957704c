"""``fgai table1 --plot``: Table I as bars, this code's value beside the paper's for each row.

One panel per metric (e_ss, t_s, overshoot, RMSE of the belief), the four rows along x, two bars
each, on linear axes from zero with their values printed (the one figure style).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from factorgraph_ai.files import save_figure

from ..figure_style import styled
from .table1 import METRICS, ROWS, UNITS

__all__ = ["draw_table1"]

_WORDS = {
    "e_ss": "steady-state error e_ss",
    "t_s": "settling time t_s",
    "os": "overshoot",
    "rmse": "RMSE of q - mu",
}


def _panel(ax, result: dict, metric: str) -> None:
    x, width = np.arange(len(ROWS)), 0.38
    for offset, (source, label, color) in zip(
        (-width / 2, width / 2), (("rows", "this code", "tab:blue"), ("paper", "paper (Table I)", "0.6"))
    ):
        values = [result[source][row][metric] for row in ROWS]
        container = ax.bar(x + offset, values, width, color=color, label=label)
        ax.bar_label(container, labels=[f"{v:.3g}" for v in values], fontsize=8, rotation=90, padding=2)
    top = max(max(result[s][r][metric] for r in ROWS) for s in ("rows", "paper"))
    ax.set_ylim(0.0, 1.35 * top if top > 0 else 1.0)
    ax.set_xticks(x, list(ROWS), rotation=20, ha="right")
    ax.set_ylabel(f"{metric} [{UNITS[metric]}]")
    ax.set_title(_WORDS[metric])
    ax.legend(loc="upper left")


@styled
def draw_table1(result: dict, path: str | os.PathLike) -> Path:
    """The four metrics of ``result`` (:func:`run_table1`'s) beside the paper's, to ``path``."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 7.0), dpi=110, layout="constrained")
    for k, metric in enumerate(METRICS):
        _panel(fig.add_subplot(2, 2, k + 1), result, metric)
    fig.suptitle(f"Table I on the 2-DOF arm: {result['trials']} trials per row, against the paper")
    return save_figure(fig, path)
