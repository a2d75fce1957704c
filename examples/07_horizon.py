"""The u-AIC with a planning horizon on the Panda's tracking run, beside the u-AIC.

    y_q  y_dq   x_hat      mu_g, mu_g'  (the reference, moved on at the goal velocity)
      \\  |    /            |        |         |
       [ x ] --dyn-- [ s[0] ] --dyn-- [ s[1] ] ...   future states, h = 10 ms apart
         |  \\       /  |   \\       /    |
       p(u|x) [ u[0] ]  p(u|s) [ u[1] ]  ...         actions: the u-AIC's law as their prior

H = 1 is the u-AIC itself (no future state); the command is u[0], clipped to the limits.
"""

from __future__ import annotations

import numpy as np

from factorgraph_ai.models import make_controller, uaic_horizon
from factorgraph_ai.sims import panda
from factorgraph_ai.sims.panda.controllers import panda_dynamics


def main(
    T: float = 4.0 + 2.0 * np.pi, horizons: tuple[int, ...] = (1, 20), figure: str | None = None
) -> dict:
    dyn = panda_dynamics()
    runs = {"u-AIC": panda.tracking(make_controller("uaic", "panda"), T=T)}
    for H in horizons:
        runs[f"horizon H={H}"] = panda.tracking(uaic_horizon(H, dynamics=dyn), T=T)
    rmse = {name: float(metrics["rmse_after_4s"][0]) for name, (_, metrics) in runs.items()}
    for name, value in rmse.items():
        print(f"{name:>14}: joint 1 tracking RMSE after 4 s {value * 1e3:.3f} mrad")
    if figure:
        draw(runs, figure)
    return {"rmse": rmse, "runs": runs}


def draw(runs: dict, path: str) -> None:
    """Joint 1's tracking error over time, one line per controller."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 3))
    ax = fig.subplots()
    for name, (traj, metrics) in runs.items():
        error = (traj["q"][:, 0] - traj["reference"][:, 0]) * 1e3
        ax.plot(traj["t"], error, lw=0.8, label=f"{name} (RMSE {metrics['rmse_after_4s'][0] * 1e3:.2f} mrad)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q1 - q1_ref [mrad]")
    ax.legend(fontsize=8)
    fig.savefig(path, bbox_inches="tight")


if __name__ == "__main__":
    main(figure="horizon_tracking.png")
