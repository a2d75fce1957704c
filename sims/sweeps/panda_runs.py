"""A chunk of Panda runs: each trial its own perturbed model, simulator and controller,
the runs spread over threads or forked processes (sims/batch.py).

Model errors act on a copy of the built-in model: every link's mass and inertia, and the
joint damping, are scaled. The robot's gravity compensation keeps the *nominal* masses (as
Franka's torque interface does, with its own model), so a mass error leaves a gravity
residual for the controller: MuJoCo's per-body ``gravcomp`` is set to 1 / mass factor.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle
import threading
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..batch import map_runs
from ..panda import (
    TRACKING_BASE_POSE,
    PandaModel,
    PandaSim,
    collision_experiment,
    collision_metrics,
    interaction_experiment,
    interaction_metrics,
    load_panda,
    panda_controller,
    run,
    tracking_experiment,
    tracking_metrics,
)
from .perturbations import PERTURBATIONS, PandaSetup, draw_columns, tables_for

__all__ = ["PANDA_METRICS", "run_panda_chunk", "perturbed_panda", "panda_trial"]

NOISE_Q, NOISE_DQ = 1e-4, 2e-3  # the Panda experiments' nominal sensor noise (rad, rad/s)

#: experiment -> the per-run metrics it yields (names from the metric vocabulary)
PANDA_METRICS = {
    "tracking": ("tracking_rmse", "rmse_belief", "peak_torque", "effort", "rms_jerk"),
    "interaction": ("overshoot_rad", "peak_torque_hold", "rmse_belief", "effort", "rms_jerk"),
    "collision": ("e_ss", "t_s", "overshoot_pct", "rmse_belief", "contact_time_s", "effort", "rms_jerk"),
}


def perturbed_panda(mass: float = 1.0, inertia: float = 1.0, damping: float = 1.0) -> PandaModel:
    """The built-in Panda with scaled link masses, inertias and joint damping; the gravity
    compensation stays that of the nominal masses."""
    nominal = load_panda("builtin")
    if mass == inertia == damping == 1.0:
        return nominal
    m = copy.copy(nominal.model)
    bodies, dofs = nominal.body_ids, nominal.dof_adr
    m.body_mass[bodies] *= mass
    m.body_inertia[bodies] *= inertia
    m.body_gravcomp[bodies] = 1.0 / mass
    m.dof_damping[dofs] *= damping
    return dataclasses.replace(nominal, model=m, source=f"{nominal.source} (perturbed)")


def _experiment(name: str, s: PandaSetup, model: PandaModel, duration: float | None):
    # the experiments' keywords, of mixed types (floats and the model)
    noise: dict[str, Any] = dict(
        noise_q=NOISE_Q * s.noise_scale, noise_dq=NOISE_DQ * s.noise_scale, model=model
    )
    length: dict[str, Any] = {} if duration is None else {"T": duration}
    pose = TRACKING_BASE_POSE + s.goal_offset
    if name == "tracking":
        return tracking_experiment((1,), base_pose=pose, **length, **noise)
    if name == "interaction":
        return interaction_experiment(q_set=pose, **length, **noise)
    return collision_experiment(q_start=pose, **length, **s.experiment, **noise)


def _scalars(name: str, traj: dict, exp: Any) -> dict[str, float]:
    """One number per metric of the run: joints averaged (RMSE, jerk) or their worst (peaks)."""
    u = traj["u"]
    common = {"effort": float(np.mean(u * u))}
    if name == "tracking":
        m = tracking_metrics(traj)
        moving = list(np.asarray(exp.info["joints"]) - 1)
        return {
            **common,
            "tracking_rmse": float(np.mean(m["rmse_after_4s"][moving])),
            "rmse_belief": float(np.mean(m["rmse_belief"])),
            "peak_torque": float(np.max(m["peak_torque"])),
            "rms_jerk": float(np.mean(m["rms_jerk"])),
        }
    if name == "interaction":
        m = interaction_metrics(traj, exp)
        return {
            **common,
            "overshoot_rad": float(np.max(m["overshoot_rad"])),
            "peak_torque_hold": float(np.max(m["peak_torque_hold"])),
            "rmse_belief": float(np.mean(m["rmse_belief"])),
            "rms_jerk": float(np.mean(m["rms_jerk"])),
        }
    m = collision_metrics(traj, exp)
    rate = np.diff(u, axis=0) / traj["dt"]
    jerk = float(np.mean(np.sqrt(np.mean(rate * rate, axis=0))))
    return {**common, "rms_jerk": jerk, **{k: float(m[k]) for k in PANDA_METRICS["collision"][:5]}}


def panda_trial(
    experiment: str,
    controller: str,
    options: Mapping[str, Any],
    row: Mapping[str, float],
    tables: Mapping[str, Any],
    seed: int,
    trial_id: int,
    duration: float | None,
    template: Any = None,
) -> dict[str, float]:
    """One Panda run of a sweep: its set-up from the drawn ``row``, then its metrics.
    ``template``: the controller as built (its copy runs; building it again is the same
    controller, at several times the cost, all of it holding the GIL)."""
    s = PandaSetup()
    for name in tables_for(tables, "panda"):
        apply = PERTURBATIONS[name].apply_panda
        if apply is not None:
            apply(row, s)
    model = perturbed_panda(s.mass, s.inertia, s.damping)
    exp = _experiment(experiment, s, model, duration)
    ctrl = panda_controller(controller, **options) if template is None else _copy_of(template)
    # the run's noise stream from (seed, trial): the same trial draws the same noise in any chunk
    noise_seed = int(np.random.SeedSequence(seed, spawn_key=(int(trial_id),)).generate_state(1)[0])
    traj = run(ctrl, exp, seed=noise_seed, monitor=False, sim=_reused_sim(exp))
    return _scalars(experiment, traj, exp)


#: the last controller template and its pickle (None: it cannot be pickled, copies are deep)
_pickled: dict[str, Any] = {"template": None, "blob": None}
_pickled_lock = threading.Lock()


def _copy_of(template: Any) -> Any:
    """A fresh copy of the controller ``template``: unpickled from the template's pickle, made
    once (0.20 ms a copy of the u-AIC against 0.56 ms for copy.deepcopy, all of it holding the
    GIL: issue 23); a template that pickle refuses (a lambda in it) is deep-copied. Pickle
    stores every array whole and every shared reference once, as deepcopy does: the same
    controller."""
    with _pickled_lock:
        if _pickled["template"] is not template:
            try:
                blob = pickle.dumps(template, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # noqa: BLE001 -- any refusal of pickle: the deep copy still works
                blob = None
            _pickled.update(template=template, blob=blob)
        blob = _pickled["blob"]
    return copy.deepcopy(template) if blob is None else pickle.loads(blob)


#: each thread's simulator of the nominal Panda, kept for its next run
_sims = threading.local()


def _reused_sim(exp: Any) -> PandaSim | None:
    """This thread's simulator for ``exp`` when a run can reuse it (run() resets it and gives it
    the run's noise and seed: 0.2 ms against 1.0-1.5 ms to build one, holding the GIL); None
    (run() builds one) for a model other than the one it simulates, or for experiments with a
    disturbance script or a set-up, which may change the simulator's model (holds, the
    obstacle's size) beyond what a reset restores."""
    if exp.disturbance is not None or exp.setup is not None or not isinstance(exp.model, PandaModel):
        return None
    sim = getattr(_sims, "sim", None)
    if sim is None or sim.panda is not exp.model:
        sim = _sims.sim = PandaSim(exp.model, noise_q=exp.noise_q, noise_dq=exp.noise_dq)
    return sim


def map_threads(fn: Callable[[int], dict], count: int, threads: int, kind: str = "threads") -> list[dict]:
    """``[fn(0), ..., fn(count - 1)]``, on ``threads`` threads (or forked processes) when more than one."""
    return map_runs(fn, count, threads, kind)


def run_panda_chunk(
    tables: Mapping[str, Mapping[str, Any]],
    experiment: str,
    controller: str,
    options: Mapping[str, Any],
    seed: int,
    trial_ids: np.ndarray,
    duration: float | None,
    threads: int = 1,
    kind: str = "threads",
) -> dict[str, np.ndarray]:
    """Runs ``trial_ids`` of the Panda sweep, ``threads`` at a time (threads, or forked processes
    with ``kind="processes"``, see sims/batch.py): drawn columns and metrics [B]."""
    trial_ids = np.asarray(trial_ids, dtype=np.int64)
    columns = draw_columns(tables, "panda", seed, trial_ids)
    template = panda_controller(controller, **options)

    def one(i: int) -> dict:
        row = {k: float(v[i]) for k, v in columns.items()}
        trial = int(trial_ids[i])
        return panda_trial(experiment, controller, options, row, tables, seed, trial, duration, template)

    results = map_threads(one, trial_ids.size, threads, kind)
    metrics = {m: np.array([r[m] for r in results], float) for m in PANDA_METRICS[experiment]}
    return {"trial": trial_ids, **columns, **metrics}
