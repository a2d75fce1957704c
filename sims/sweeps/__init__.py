"""Sweeps and tuning past one machine: Monte-Carlo robustness studies and automatic tuning of
registry controllers, chunk by chunk on Dask workers (or in this process).

- ``spec``: the sweep spec (TOML) and its checks; ``perturbations``: what a sweep varies
  (goals, initial states, collisions, model errors, sensor noise) and the faults' extension point.
- ``arm``: a chunk of 2-DOF trials as one batched array program; ``panda_runs``: a chunk of
  Panda runs on a thread pool.
- ``engine``: Dask (embedded LocalCluster or an existing scheduler) or in-process;
  ``folder``: the results folder, its finished chunks and ``--resume``.
- ``sweep``: :func:`run_sweep`; ``outputs``: the trial table, the summary, the figures.
- ``tune``: :func:`run_tune` (Optuna ask/tell), the best parameters written as a preset file
  (:mod:`factorgraph_ai.sims.presets`) that ``--config`` and :func:`load_config` read;
  ``cli``: ``fgai sweep``, ``fgai tune``.
"""

from __future__ import annotations

from ..presets import Config, load_config, write_config
from .engine import EngineError, EngineOptions, open_engine
from .folder import FolderError
from .perturbations import PERTURBATIONS, Perturbation, register_perturbation
from .spec import SpecError, SweepSpec, load_sweep_spec, sweep_spec
from .sweep import Chunk, SweepResult, plan_chunks, run_sweep
from .tune import TuneResult, run_tune
from .tune_spec import TuneSpec, load_tune_spec, tune_spec

__all__ = [
    "EngineError",
    "EngineOptions",
    "open_engine",
    "FolderError",
    "PERTURBATIONS",
    "Perturbation",
    "register_perturbation",
    "SpecError",
    "SweepSpec",
    "load_sweep_spec",
    "sweep_spec",
    "Chunk",
    "SweepResult",
    "plan_chunks",
    "run_sweep",
    "Config",
    "load_config",
    "write_config",
    "TuneResult",
    "run_tune",
    "TuneSpec",
    "load_tune_spec",
    "tune_spec",
]
