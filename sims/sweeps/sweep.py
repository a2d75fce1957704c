"""``run_sweep``: a robustness study, chunk by chunk on the engine, into a results folder.

>>> from factorgraph_ai.sims.sweeps import sweep_spec, plan_chunks
>>> spec = sweep_spec({"plant": "arm2dof", "controllers": ["aic"], "trials": 250, "chunk": 100})
>>> [(c.name, c.count) for c in plan_chunks(spec)]
[('aic-0000000', 100), ('aic-0000100', 100), ('aic-0000200', 50)]
"""

from __future__ import annotations

import os
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from factorgraph_ai.checks import within_budget
from factorgraph_ai.folders import results_folder

from .arm import run_arm_chunk
from .engine import EngineOptions, open_engine
from .folder import ResultsFolder, open_results
from .outputs import write_outputs
from .panda_runs import run_panda_chunk
from .spec import SweepSpec

__all__ = [
    "Chunk",
    "plan_chunks",
    "chunk_call",
    "run_sweep",
    "SweepResult",
    "collect",
    "spec_ticks",
    "TICK_BUDGET",
]

#: the largest run the sweeps start without being asked twice (--yes): controller ticks in all,
#: 250 times the paper's Table I (2 controllers x 100 trials x 20 s at 1 kHz = 4e6 ticks)
TICK_BUDGET = 1e9
#: each Panda experiment's default length (s) (sims/panda/experiments.py), for the estimate
PANDA_SECONDS = {"tracking": 4.0 + 2.0 * np.pi, "interaction": 15.0, "collision": 10.0}
#: the figures a sweep draws into its --figures folder
FIGURE_NAMES = ("distributions.png", "model_error.png")
#: the plants' control step (s)
CONTROL_DT = 1e-3


@dataclass(frozen=True)
class Chunk:
    """Trials ``first`` .. ``first + count - 1`` of one controller: the unit of work."""

    controller: str
    first: int
    count: int

    @property
    def name(self) -> str:
        return f"{self.controller}-{self.first:07d}"

    @property
    def trial_ids(self) -> np.ndarray:
        return np.arange(self.first, self.first + self.count, dtype=np.int64)


@dataclass
class SweepResult:
    """Every trial's columns (``controller`` among them), in controller then trial order, and
    the files written (by role: trials, summary, figures)."""

    spec: SweepSpec
    trials: dict[str, np.ndarray]
    files: dict[str, Path]


def spec_ticks(spec: SweepSpec) -> float:
    """How many controller ticks ``spec`` runs in all (the size estimate of the budget check)."""
    seconds = spec.duration if spec.duration is not None else PANDA_SECONDS[str(spec.experiment)]
    return float(len(spec.controllers)) * float(spec.trials) * seconds / CONTROL_DT


def plan_chunks(spec: SweepSpec) -> list[Chunk]:
    """The chunks of a spec: fixed by ``trials`` and ``chunk``, never by the worker count."""
    return [
        Chunk(name, first, min(spec.chunk, spec.trials - first))
        for name in spec.controllers
        for first in range(0, spec.trials, spec.chunk)
    ]


def chunk_call(spec: SweepSpec, chunk: Chunk) -> tuple[Callable[..., dict], tuple]:
    """The function and arguments that compute one chunk (what a worker runs)."""
    options = dict(spec.options.get(chunk.controller, {}))
    tables = {k: dict(v) for k, v in spec.tables.items()}
    if spec.plant == "arm2dof":
        duration = cast(float, spec.duration)  # sweep_spec always gives the arm one
        return run_arm_chunk, (tables, chunk.controller, options, spec.seed, chunk.trial_ids, duration)
    args = (tables, spec.experiment, chunk.controller, options, spec.seed, chunk.trial_ids, spec.duration)
    return run_panda_chunk, (*args, spec.threads)


def collect(spec: SweepSpec, results: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The chunks' columns joined in plan order, with the controller of every row."""
    chunks = plan_chunks(spec)
    parts = [results[c.name] for c in chunks]
    trials = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    trials["controller"] = np.concatenate([np.full(c.count, c.controller) for c in chunks])
    return trials


def _run_missing(spec: SweepSpec, folder: ResultsFolder, engine: EngineOptions, on_chunk: Any) -> None:
    """Every chunk not in the folder yet, on the engine; each saved the moment it arrives."""
    todo = [c for c in plan_chunks(spec) if not folder.done(c.name)]
    if not todo:
        return
    calls = [chunk_call(spec, c) for c in todo]
    fn = calls[0][0]
    with open_engine(engine) as eng:
        for i, arrays in eng.map(fn, [args for _, args in calls]):
            folder.save(todo[i].name, arrays)
            if on_chunk is not None:
                on_chunk(todo[i], arrays)


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    engine: EngineOptions | None = None,
    resume: bool = False,
    on_chunk: Callable[[Chunk, dict], None] | None = None,
    figures: bool | Path = True,
    force: bool = False,
    yes: bool = False,
) -> SweepResult:
    """Run ``spec`` on the engine into the folder ``out``: the chunks (kept if interrupted,
    continued by ``resume=True``), then every trial's metrics, the summary and the figures.
    ``on_chunk(chunk, arrays)`` is called as each chunk is saved; ``figures``: False for none,
    or a folder for them (default: ``out``). The folder is held by the folder guard for the
    whole run (a second run into it is refused); ``force`` writes beside foreign files (kept)
    or starts an earlier run's folder over. A spec over :data:`TICK_BUDGET` is refused with a
    :class:`~factorgraph_ai.checks.BudgetError` naming its estimate unless ``yes``."""
    within_budget(spec_ticks(spec), TICK_BUDGET, "controller ticks", confirmed=yes, how="pass --yes")
    manifest = {"kind": "sweep", "spec": spec.as_dict()}
    with ExitStack() as claimed:
        folder = claimed.enter_context(open_results(out, "sweep", manifest, resume, force))
        if isinstance(figures, Path) and Path(os.path.realpath(figures)) != folder.out:
            # a folder of its own: claimed up front too, so a refusal costs no run
            claimed.enter_context(
                results_folder(figures, "sweep", manifest, force=force, outputs=FIGURE_NAMES)
            )
        _run_missing(spec, folder, engine or EngineOptions(), on_chunk)
        trials = collect(spec, {c.name: folder.load(c.name) for c in plan_chunks(spec)})
        files = write_outputs(spec, trials, Path(out), figures=figures)
    return SweepResult(spec, trials, files)
