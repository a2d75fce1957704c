"""A chunk of 2-DOF trials as one batched array program: draw, set up, simulate, measure.

The chunk is the unit of work of the engine. Its trials are given by their global ids, and
every number of a trial (its draws, its sensor noise, its arm) derives from (seed, id), with
elementwise arithmetic only, so a trial's metrics are bit for bit the same in any chunk.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from factorgraph_ai.models import make_controller

from ..arm2dof import Q0, Arm2DofParams, simulate
from ..metrics import MetricAccumulator
from .perturbations import PERTURBATIONS, ArmSetup, draw_columns, tables_for

__all__ = ["ARM_METRICS", "EffortAccumulator", "run_arm_chunk", "arm_params"]

DT = 1e-3
NOMINAL_NOISE = 1e-3  # the paper's sensor noise (rad, rad/s)
#: the per-trial metrics of an arm sweep (names from the metric vocabulary). The settling time is
#: Table I's ``t_s`` (after the collision's start; T - t_c when the arm never settles, as the
#: authors' script counts it), and ``settled`` says which trials did: a summary's ``t_s`` mean
#: includes the unsettled trials at T - t_c, and the ``settled`` mean is the fraction that settled.
ARM_METRICS = ("e_ss", "t_s", "overshoot_pct", "settled", "rmse_belief", "effort", "rms_jerk")


class EffortAccumulator:
    """Streaming ``effort`` (mean of u^2 over ticks and joints) and ``rms_jerk`` (RMS of
    (u_k - u_{k-1}) / h over ticks, averaged over the joints), O(B) memory."""

    def __init__(self, batch: int, dt: float) -> None:
        self.dt = float(dt)
        self.n = 0
        self._u_sq = np.zeros((batch, 2))
        self._rate_sq = np.zeros((batch, 2))
        self._last = np.zeros((batch, 2))

    def update(self, t: float, q: Any, dq: Any = None, u: Any = None, mu: Any = None) -> None:
        u = np.asarray(u, float)
        self._u_sq += u * u
        if self.n:
            rate = (u - self._last) / self.dt
            self._rate_sq += rate * rate
        self._last[...] = u
        self.n += 1

    def result(self) -> dict[str, np.ndarray]:
        effort = np.mean(self._u_sq / max(self.n, 1), axis=1)
        jerk = np.mean(np.sqrt(self._rate_sq / max(self.n - 1, 1)), axis=1)
        return {"effort": effort, "rms_jerk": jerk}


def arm_params(mass: float, inertia: float, friction: float) -> Arm2DofParams:
    """The paper's arm with every link mass, every inertia and the friction scaled."""
    p = Arm2DofParams()
    return Arm2DofParams(
        I1z=p.I1z * inertia,
        I2z=p.I2z * inertia,
        m1=p.m1 * mass,
        m2=p.m2 * mass,
        D=(p.D[0] * friction, p.D[1] * friction),
    )


def _setup(tables: Mapping[str, Mapping[str, Any]], columns: Mapping[str, np.ndarray], B: int) -> ArmSetup:
    ones, zeros = np.ones(B), np.zeros(B)
    setup = ArmSetup(
        goal=np.zeros((B, 2)),
        q0=np.broadcast_to(np.asarray(Q0, float), (B, 2)).copy(),
        collision_start=zeros,
        collision_duration=zeros,
        mass=ones,
        inertia=ones,
        friction=ones,
        noise_scale=ones,
    )
    for name in tables_for(tables, "arm2dof"):
        apply = PERTURBATIONS[name].apply_arm
        if apply is not None:
            apply(columns, setup)
    return setup


def run_arm_chunk(
    tables: Mapping[str, Mapping[str, Any]],
    controller: str,
    options: Mapping[str, Any],
    seed: int,
    trial_ids: np.ndarray,
    duration: float,
) -> dict[str, np.ndarray]:
    """Trials ``trial_ids`` of registry controller ``controller`` (with ``options``) on the
    perturbed arms: their drawn columns and metrics, arrays [B] by name, in trial order."""
    trial_ids = np.asarray(trial_ids, dtype=np.int64)
    B = trial_ids.size
    columns = draw_columns(tables, "arm2dof", seed, trial_ids)
    s = _setup(tables, columns, B)
    arms = [arm_params(m, i, f) for m, i, f in zip(s.mass, s.inertia, s.friction)]
    metrics = MetricAccumulator(s.goal, s.collision_start, T=duration)
    effort = EffortAccumulator(B, DT)
    simulate(
        make_controller(controller, "arm2dof", **options),
        goal=s.goal,
        T=duration,
        dt=DT,
        collision=(s.collision_start, s.collision_duration),
        seed=seed,
        record=False,
        accumulators=[metrics, effort],
        noise_std=NOMINAL_NOISE * np.repeat(s.noise_scale[:, None], 2, axis=1),
        params=arms,
        q0=s.q0,
        trial_ids=trial_ids,
    )
    measured = {**metrics.result(), **effort.result()}
    return {"trial": trial_ids, **columns, **{m: np.asarray(measured[m], float) for m in ARM_METRICS}}
