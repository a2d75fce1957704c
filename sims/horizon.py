"""What a planning horizon buys: the horizon u-AIC (``uaic_horizon``) against the u-AIC and the
AIC on the 2-DOF arm (Table I's trials, without and with the collision) and on the Panda
(tracking, interaction, collision), for horizons H in :data:`HORIZONS`.

- Arm: the first ``trials`` trials of each Table I row, one batch; Table I's metrics (steady-
  state error, settling time, overshoot, belief RMSE) and the peak torque. The horizon
  controller plans with the arm's inertia and friction at the start pose (hanging down) and
  runs the paper variant with the Table I script's gains; its integral starts each trial at
  zero (the u-AIC rows carry it, as the authors' script does; ``uaic (paper)`` does not).
- Panda: each experiment's metrics on its moving joint(s), and the time at the torque limits.

The docs page docs/horizon.md shows the table measured with :func:`horizon_study`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from factorgraph_ai.models import UAIC, JointDynamics, make_controller, uaic_horizon

from .arm2dof import Q0, Arm2DofParams, simulate
from .arm2dof.plant import mass_matrix
from .arm2dof.table1 import run_controller
from .arm2dof.trials import load_trial_pair
from .metrics import MetricAccumulator, table_row

__all__ = ["HORIZONS", "arm_dynamics", "arm_rows", "panda_rows", "horizon_study", "PeakTorque"]

HORIZONS = (1, 5, 20, 50)


def arm_dynamics() -> JointDynamics:
    """The 2-DOF arm's inertia at rest (hanging down) and its joint friction."""
    arm = Arm2DofParams()
    return JointDynamics(mass_matrix(arm, np.array(Q0)), np.array(arm.D))


class PeakTorque:
    """An accumulator of ``simulate``: the largest |u| of each trial."""

    def __init__(self) -> None:
        self.peak: np.ndarray | None = None

    def update(self, t: float, q: np.ndarray, dq: np.ndarray, u: np.ndarray, mu: np.ndarray) -> None:
        now = np.max(np.abs(u), axis=-1)
        self.peak = now if self.peak is None else np.maximum(self.peak, now)


def _arm_row(controller: Any, trials: int, T: float, seed: int) -> tuple[dict, dict]:
    """Both Table I rows (free, collision) of ``controller`` over the first ``trials`` trials."""
    free, coll = load_trial_pair()
    n = min(trials, len(free["goal"]))
    goal = np.concatenate([free["goal"][:n], coll["goal"][:n]])
    start = np.concatenate([np.zeros(n), coll["collision_start"][:n]])
    duration = np.concatenate([np.zeros(n), coll["collision_duration"][:n]])
    acc, peak = MetricAccumulator(goal, start, T=T), PeakTorque()
    simulate(controller, goal=goal, T=T, collision=(start, duration), seed=seed, record=False,
             accumulators=[acc, peak])  # fmt: skip
    per_trial = acc.result()
    rows = []
    for part in (slice(0, n), slice(n, 2 * n)):
        row = table_row({k: np.asarray(v)[part] for k, v in per_trial.items()})
        rows.append(dict(row, peak_torque=float(np.mean(peak.peak[part]))))  # type: ignore[index]
    return rows[0], rows[1]


def arm_controllers(horizons: Sequence[int]) -> dict[str, Callable[[], Any]]:
    """The arm's rows: the AIC and u-AIC of Table I, the u-AIC's paper variant, the horizons."""
    makers: dict[str, Callable[[], Any]] = {
        "aic": lambda: make_controller("aic", "arm2dof"),
        "uaic (paper)": lambda: UAIC(preset="paper-2dof", variant="paper"),
    }
    dyn = arm_dynamics()
    for H in horizons:
        makers[f"horizon H={H}"] = functools.partial(uaic_horizon, H, preset="paper-2dof", dynamics=dyn)
    return makers


def arm_rows(horizons: Sequence[int] = HORIZONS, trials: int = 20, T: float = 20.0, seed: int = 0) -> dict:
    """name -> {"free": row, "collision": row} on the 2-DOF arm (see the module docstring)."""
    out = {}
    free, coll, _ = run_controller("u-AIC", trials, T=T, seed=seed)  # Table I's u-AIC, its protocol
    out["uaic (Table I)"] = {"free": free, "collision": coll}
    for name, make in arm_controllers(horizons).items():
        free, coll = _arm_row(make(), trials, T, seed)
        out[name] = {"free": free, "collision": coll}
    return out


def _panda_metrics(controller_maker: Callable[[], Any], seed: int) -> dict:
    from .panda import collision, interaction, tracking

    _, track = tracking(controller_maker(), seed=seed)
    _, inter = interaction(controller_maker(), seed=seed)
    _, coll = collision(controller_maker(), seed=seed)
    return {
        "tracking_rmse_rad": float(track["rmse_after_4s"][0]),
        "tracking_peak_torque": float(track["peak_torque"][0]),
        "interaction_overshoot_rad": float(np.max(inter["overshoot_rad"])),
        "interaction_peak_torque_hold": float(np.max(inter["peak_torque_hold"])),
        "interaction_time_at_limit_s": float(np.sum(inter["time_at_limit_s"])),
        "collision_overshoot_pct": float(coll["overshoot_pct"]),
        "collision_t_s": float(coll["t_s"]),
        "collision_e_ss": float(coll["e_ss"]),
        "collision_time_at_limit_s": float(np.sum(coll["time_at_limit_s"])),
    }


def panda_rows(horizons: Sequence[int] = HORIZONS, seed: int = 0) -> dict:
    """name -> the Panda metrics of the u-AIC, the AIC and each horizon (see the module docstring)."""
    from .panda.controllers import panda_dynamics

    dyn = panda_dynamics()
    makers: dict[str, Callable[[], Any]] = {
        "uaic": lambda: make_controller("uaic", "panda"),
        "aic": lambda: make_controller("aic", "panda"),
    }
    for H in horizons:
        makers[f"horizon H={H}"] = functools.partial(uaic_horizon, H, dynamics=dyn)
    return {name: _panda_metrics(make, seed) for name, make in makers.items()}


def horizon_study(horizons: Sequence[int] = HORIZONS, trials: int = 20, seed: int = 0) -> dict:
    """Both robots' rows (what docs/horizon.md tabulates)."""
    return {"arm": arm_rows(horizons, trials, seed=seed), "panda": panda_rows(horizons, seed)}
