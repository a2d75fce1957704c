"""The paper's collision figure: AIC and u-AIC side by side on the figure case
(goal [-0.2, 0.3], arm blocked from 2 s for 3 s, T = 10 s), joint 1.

Rows: belief mu_1, position q_1 and the goal, with the collision window shaded orange;
the actions u_1 and u_2; the sensory prediction error; and the free energy.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from factorgraph_ai.files import save_figure

from ..figure_style import controller_color, free_energy, styled
from .simulate import Trajectory, simulate

GOAL = np.array([-0.2, 0.3])
COLLISION = (2.0, 3.0)
T_FIGURE = 10.0
PAPER_BELIEF_AT_4S = -0.304


def run_figure_case(
    variant: str = "matlab", plant: str = "analytic", seed: int = 0, options: dict | None = None
) -> dict[str, Trajectory]:
    """The figure case run with the AIC and the u-AIC (recorded), by row label; ``options``:
    registry name ("aic", "uaic") -> settings over the figure's presets (``--set``, ``--config``)."""
    from factorgraph_ai.models import AIC, UAIC

    options = options or {}
    aic = simulate(
        AIC(preset="paper-2dof", **options.get("aic", {})),
        plant=plant,
        goal=GOAL,
        T=T_FIGURE,
        collision=COLLISION,
        seed=seed,
    )
    uaic = simulate(
        UAIC(preset="paper-2dof-figure", **{"variant": variant, **options.get("uaic", {})}),
        plant=plant,
        goal=GOAL,
        T=T_FIGURE,
        collision=COLLISION,
        seed=seed,
    )
    return {"AIC": aic, "u-AIC": uaic}


def belief_at(traj: Trajectory, t: float, joint: int = 0) -> float:
    """The recorded belief mu of ``joint`` at the tick nearest time t (s)."""
    return float(traj.mu[int(round(t / (traj.t[1] - traj.t[0]))), joint])


@styled
def draw_collision_figure(runs: dict[str, Trajectory], path: str | os.PathLike) -> Path:
    """The figure of :func:`run_figure_case`'s runs, one column each, saved to ``path``."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 10), dpi=110)
    axes = fig.subplots(4, 2, sharex=True)
    for row in (0, 1, 2):  # position, torque and SPE are comparable across the two; F is not
        axes[row, 1].sharey(axes[row, 0])
    start, duration = COLLISION
    for col, (name, traj) in enumerate(runs.items()):
        t = traj.t
        ax = axes[0, col]
        ax.plot(t, traj.mu[:, 0], label=r"belief $\mu_1$")
        ax.plot(t, traj.q[:, 0], "--", label=r"position $q_1$")
        ax.plot(t, np.full_like(t, GOAL[0]), ":", color="k", label=r"goal $\mu_{g,1}$")
        ax.set_title(name, color=controller_color(name, "k"))
        ax.set_ylabel("joint 1 [rad]")
        ax.legend(loc="lower right", fontsize=8)
        axes[1, col].plot(t, traj.u[:, 0], label="$u_1$")
        axes[1, col].plot(t, traj.u[:, 1], label="$u_2$")
        axes[1, col].set_ylabel("torque [N m]")
        axes[1, col].legend(loc="upper right", fontsize=8)
        axes[2, col].plot(t, traj.spe, color="tab:red")
        # log scale: the u-AIC's SPE sits orders of magnitude below the AIC's, not at zero
        axes[2, col].set_yscale("log", nonpositive="mask")
        axes[2, col].set_ylabel("sensory prediction error [-]")
        free_energy(axes[3, col], t, traj.free_energy, "tab:purple")
        axes[3, col].set_xlabel("time [s]")
        for row in axes[:, col]:
            row.axvspan(start, start + duration, color="orange", alpha=0.25, lw=0)
            row.grid(alpha=0.3)
    fig.suptitle("2-DOF arm blocked from 2 s to 5 s (orange): joint 1")
    fig.tight_layout()
    return save_figure(fig, path, dpi=fig.dpi)
