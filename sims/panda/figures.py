"""The Panda figures of the paper's "7-DOF Panda arm" section, from trajectories of
:func:`factorgraph_ai.sims.panda.run`, in the style of :mod:`factorgraph_ai.sims.figure`
(a ``matplotlib.figure.Figure``, no pyplot; windows shaded orange with ``axvspan`` alpha 0.25).

- :func:`draw_tracking_figure`: joint 1 (or another joint), one column per controller. Top
  row: the reference q_ref, the position q and the belief mu over the whole run, with a
  dashed line at t = 4 s, where the paper's plot starts ("after running them for 4 seconds");
  the region before it is greyed. Bottom row: the tracking error q - q_ref and the belief
  error mu - q.
- :func:`draw_interaction_figure`: joint 3 (the joint the paper plots, "the most affected
  one"), one column per controller. The push, pull and hold windows, read from the
  trajectory's ``force_body`` and ``hold_active`` rows, are shaded orange and labelled. Top
  row: the set point, q and mu; bottom row: the commanded torque u (before clipping) and the
  joint's torque limit when it is within reach.
- :func:`draw_collision_figure`: the step reach of the collision experiment (joint 1 by
  default), one column per controller, the time the obstacle is present shaded orange. Top
  row: the goal, q and mu; bottom row: the commanded torque.

All take ``{title: trajectory}`` (in column order) and a path, and return the path.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai.files import save_figure

from ..figure_style import free_energy, log_axis_if_wide, styled

__all__ = [
    "draw_tracking_figure",
    "draw_interaction_figure",
    "draw_collision_figure",
    "interaction_windows",
    "PAPER_PLOT_START",
]

#: The paper plots the tracking response after the controllers have run for 4 s.
PAPER_PLOT_START = 4.0
WINDOW_COLOR = "orange"
WINDOW_ALPHA = 0.25


def _intervals(mask: ArrayLike) -> list[tuple[int, int]]:
    """(first tick, one past the last tick) of each run of True in ``mask``."""
    mask = np.asarray(mask, bool)
    if not mask.any():
        return []
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def interaction_windows(traj: dict) -> list[tuple[str, float, float]]:
    """``(label, start, end)`` [s] of the interaction windows in a trajectory, in time order.

    A force window is a run of ticks with a pushed link (``force_body >= 0``); it is a "push"
    when its force points the way of the first force window's and a "pull" otherwise. A hold
    window is a run of ticks with any joint held (``hold_active``).
    """
    t = np.asarray(traj["t"], float)
    dt = float(traj.get("dt", t[1] - t[0] if len(t) > 1 else 1e-3))
    end_time = lambda k: t[k - 1] + dt  # noqa: E731 - the end of the last tick in the window
    windows = []
    if "force_body" in traj:
        body = np.asarray(traj["force_body"])
        force = np.asarray(traj["force"], float)[:, :3]
        first = None
        for a, b in _intervals(body >= 0):
            f = force[a:b][np.argmax(np.linalg.norm(force[a:b], axis=1))]
            if first is None:
                first = f
            windows.append(
                ("push" if float(np.dot(f, first)) >= 0 else "pull", float(t[a]), float(end_time(b)))
            )
    if "hold_active" in traj:
        held = np.asarray(traj["hold_active"], bool).any(axis=1)
        windows += [("hold", float(t[a]), float(end_time(b))) for a, b in _intervals(held)]
    return sorted(windows, key=lambda w: w[1])


#: Rows of every Panda figure: the state, the torque (or error), the free energy, the SPE.
ROWS = 4


def _figure_grid(runs: dict) -> tuple[Any, np.ndarray]:
    """A figure of :data:`ROWS` rows and one column per run. The state, torque and SPE rows share
    their y-axes across the columns (the quantities are comparable); the free energy does not
    (each controller's F is a different sum of terms)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 9.5), dpi=110)
    axes = fig.subplots(ROWS, len(runs), sharex=True, squeeze=False)
    for row in (0, 1, 3):
        for ax in axes[row, 1:]:
            ax.sharey(axes[row, 0])
    return fig, axes


def _monitor_rows(column: np.ndarray, traj: dict) -> None:
    """The free energy (linear, with an offset) and the sensory prediction error (log when it
    spans decades) each tick; a note for controllers that have neither (the baselines record NaN)."""
    t = np.asarray(traj["t"], float)
    for ax, key, label, color in (
        (column[2], "free_energy", "free energy F", "tab:purple"),
        (column[3], "spe", "SPE", "tab:red"),
    ):
        values = np.asarray(traj.get(key, np.full(len(t), np.nan)), float)
        if not np.any(np.isfinite(values)):
            ax.text(
                0.5,
                0.5,
                f"no {label} (no generative model)",
                ha="center",
                va="center",
                transform=ax.transAxes,
                fontsize=8,
                color="0.4",
            )
            ax.set_ylabel(f"{label} [nats]" if key == "free_energy" else f"{label} [-]")
        elif key == "free_energy":
            free_energy(ax, t, values, color)
        else:
            ax.plot(t, values, color=color, lw=0.8, label=label)
            log_axis_if_wide(ax, values)
            ax.set_ylabel(f"{label} [-]")
    column[1].set_xlabel("")
    column[3].set_xlabel("time [s]")


def _belief_band(ax: Any, t: np.ndarray, mu: np.ndarray, traj: dict, j: int) -> None:
    """+-2 sigma of the position belief, from the toolkit's Laplace covariance (when recorded),
    drawn only when it is narrower than half the panel's curves span. With the paper's
    precisions (unit sensor variances: tuning weights, not the encoders' noise) it is about a
    radian wide and would tint the whole panel, so its width is stated in the legend instead."""
    std = np.asarray(traj.get("belief_std", np.full(7, np.nan)), float)
    if not (std.ndim == 1 and np.isfinite(std[j])):
        return
    curves = [np.asarray(line.get_ydata(), float) for line in ax.get_lines()]
    span = float(np.ptp(np.concatenate(curves))) if curves else 0.0
    if 4 * std[j] < 0.5 * span:
        ax.fill_between(t, mu - 2 * std[j], mu + 2 * std[j], alpha=0.2, lw=0, label=r"belief $\pm 2\sigma$")
    else:
        note = rf"belief $\pm 2\sigma$ = $\pm${2 * std[j]:.2f} rad: wider than the panel, not drawn"
        ax.text(0.99, 0.03, note, ha="right", va="bottom", transform=ax.transAxes, fontsize=8, color="0.35")


def _shade(column: np.ndarray, windows: Sequence[tuple[str, float, float]]) -> None:
    """Shade each ``(label, start, end)`` window down a column, labelled above its top row."""
    for label, a, b in windows:
        for row in column:
            row.axvspan(a, b, color=WINDOW_COLOR, alpha=WINDOW_ALPHA, lw=0)
        _label_above(column[0], label, 0.5 * (a + b))
    for row in column:
        row.grid(alpha=0.3)


def _finish(fig: Any, axes: np.ndarray, title: str, path: str | os.PathLike) -> Path:
    fig.suptitle(title)
    _fit_to_lines(axes[0])
    fig.tight_layout()
    return save_figure(fig, path, dpi=fig.dpi)


def _fit_to_lines(row: np.ndarray) -> None:
    """Set a row's shared y-range from its curves alone, so a wide belief band stays behind them."""
    data = [np.asarray(line.get_ydata(), float) for ax in row for line in ax.get_lines()]
    values = np.concatenate([d[np.isfinite(d)] for d in data]) if data else np.zeros(0)
    if values.size:
        lo, hi = float(values.min()), float(values.max())
        pad = 0.08 * (hi - lo) if hi > lo else 0.1
        row[0].set_ylim(lo - pad, hi + pad)


@styled
def draw_tracking_figure(
    runs: dict, path: str | os.PathLike, joint: int = 1, plot_start: float = PAPER_PLOT_START
) -> Path:
    """Reference, position and belief of ``joint`` (1-based) for each run, side by side."""
    j = int(joint) - 1
    fig, axes = _figure_grid(runs)
    for col, (name, traj) in enumerate(runs.items()):
        t = np.asarray(traj["t"], float)
        q, mu, ref = (np.asarray(traj[k], float)[:, j] for k in ("q", "mu", "reference"))
        ax = axes[0, col]
        ax.plot(t, ref, ":", color="k", lw=1.5, label=rf"reference $q_{{ref,{joint}}}$")
        ax.plot(t, q, "--", label=rf"position $q_{joint}$")
        ax.plot(t, mu, label=rf"belief $\mu_{joint}$", alpha=0.85)
        _belief_band(ax, t, mu, traj, j)
        ax.set_title(name, pad=14)
        ax.set_ylabel(f"joint {joint} [rad]")
        ax.legend(loc="lower left", fontsize=8)
        err = axes[1, col]
        err.plot(t, q - ref, color="tab:red", label=r"$q - q_{ref}$")
        err.plot(t, mu - q, color="tab:purple", alpha=0.8, label=r"$\mu - q$")
        err.axhline(0.0, color="k", lw=0.6)
        err.set_ylabel("error [rad]")
        err.legend(loc="lower left", fontsize=8)
        _monitor_rows(axes[:, col], traj)
        for row in axes[:, col]:
            if t[-1] > plot_start:
                row.axvspan(t[0], plot_start, color="0.6", alpha=0.15, lw=0)
                row.axvline(plot_start, color="0.3", ls="--", lw=1.0)
            row.grid(alpha=0.3)
        if t[-1] > plot_start:
            _label_above(ax, f"t = {plot_start:g} s: the paper's plot starts", plot_start)
    fig.suptitle(
        f"Panda reference tracking: joint {joint} follows 0.3 cos(t) (the other joints hold the base pose)"
    )
    _fit_to_lines(axes[0])
    fig.tight_layout()
    return save_figure(fig, path, dpi=fig.dpi)


@styled
def draw_interaction_figure(
    runs: dict,
    path: str | os.PathLike,
    joint: int = 3,
    windows: Sequence[tuple[str, float, float]] | None = None,
) -> Path:
    """Set point, position, belief and commanded torque of ``joint`` (1-based) for each run.

    ``windows``: ``[(label, start, end), ...]`` to shade; default :func:`interaction_windows`
    of each trajectory.
    """
    j = int(joint) - 1
    fig, axes = _figure_grid(runs)
    for col, (name, traj) in enumerate(runs.items()):
        t, u, ax, tq = _state_and_torque_rows(
            axes[:, col], name, traj, joint, f"set point $q_{{set,{joint}}}$", "lower left"
        )
        limit = float(np.asarray(traj.get("torque_limits", [np.inf] * 7))[j])
        if np.isfinite(limit) and np.abs(u).max() > 0.5 * limit:
            for s in (-1, 1):
                tq.axhline(s * limit, color="tab:red", ls="--", lw=0.8)
        tq.legend(loc="lower left", fontsize=8)
        _shade(axes[:, col], interaction_windows(traj) if windows is None else windows)
    title = f"Panda interaction: push, pull and hold away from the set point (orange), joint {joint}"
    return _finish(fig, axes, title, path)


def _label_above(ax: Any, text: str, x: float) -> None:
    """A small grey label just above the axes at data position ``x`` (a window's or a line's name)."""
    ax.annotate(
        text,
        xy=(x, 1.0),
        xycoords=("data", "axes fraction"),
        xytext=(0, 2),
        textcoords="offset points",
        ha="center",
        va="bottom",
        fontsize=8,
        color="0.3",
    )


def _state_and_torque_rows(
    column: np.ndarray, name: str, traj: dict, joint: int, reference_label: str, legend_loc: str
) -> tuple[np.ndarray, np.ndarray, Any, Any]:
    """Top row: reference, position and belief of ``joint``; bottom row: its commanded torque."""
    j = int(joint) - 1
    t = np.asarray(traj["t"], float)
    q, mu, ref, u = (np.asarray(traj[k], float)[:, j] for k in ("q", "mu", "reference", "u"))
    ax, tq = column[0], column[1]
    ax.plot(t, ref, ":", color="k", lw=1.5, label=reference_label)
    ax.plot(t, q, "--", label=rf"position $q_{joint}$")
    ax.plot(t, mu, label=rf"belief $\mu_{joint}$", alpha=0.85)
    _belief_band(ax, t, mu, traj, j)
    ax.set_title(name, pad=14)
    ax.set_ylabel(f"joint {joint} [rad]")
    ax.legend(loc=legend_loc, fontsize=8)
    tq.plot(t, u, color="tab:green", label=f"commanded torque $u_{joint}$")
    tq.set_ylabel("torque [N m]")
    _monitor_rows(column, traj)
    return t, u, ax, tq


@styled
def draw_collision_figure(runs: dict, path: str | os.PathLike, joint: int = 1) -> Path:
    """Goal, position, belief and commanded torque of ``joint`` (1-based) for each run, with the
    obstacle's presence (the trajectory's ``obstacle_enabled`` rows) shaded orange."""
    fig, axes = _figure_grid(runs)
    for col, (name, traj) in enumerate(runs.items()):
        t, u, ax, tq = _state_and_torque_rows(
            axes[:, col], name, traj, joint, f"goal $q_{{g,{joint}}}$", "best"
        )
        dt = float(traj.get("dt", t[1] - t[0] if len(t) > 1 else 1e-3))
        tq.legend(loc="best", fontsize=8)
        present = _intervals(np.asarray(traj.get("obstacle_enabled", np.zeros(len(t), bool)), bool))
        _shade(axes[:, col], [("obstacle", float(t[a]), float(t[b - 1] + dt)) for a, b in present])
    title = f"Panda step reach with an obstacle in the way (orange: present), joint {joint}"
    return _finish(fig, axes, title, path)
