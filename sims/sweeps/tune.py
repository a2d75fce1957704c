"""``run_tune``: Optuna's ask and tell, the proposals made here and evaluated on the workers.

Each round asks ``parallel`` proposals, sends every (proposal, scenario chunk) to the engine
as one task, and tells each proposal its objective: the weighted sum over ``[weights]`` of
each metric's mean over the scenarios that measure it (within a scenario, the mean over its
trials). The first proposal is the registry preset itself (every ``scale = "preset"`` factor
at 1, every other option at its preset value) when it lies inside the space, so the history
shows the paper's hand tuning beside the search. The sampler is seeded and the rounds are
fixed by ``parallel``, so the search is the same in this process and on any cluster.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from factorgraph_ai import ModelError
from factorgraph_ai.checks import within_budget
from factorgraph_ai.files import save_figure, write_text
from factorgraph_ai.folders import results_folder

from ..presets import Config, write_config
from ..table import Column, Table
from .engine import EngineOptions, open_engine
from .outputs import metric_names
from .spec import preset_values
from .sweep import TICK_BUDGET, chunk_call, plan_chunks, spec_ticks
from .tune_spec import Param, TuneSpec

__all__ = ["run_tune", "TuneResult", "options_for"]


@dataclass
class TuneResult:
    """The study, the best options (registry keywords), the paper's objective (None when the
    preset lies outside the space) and the files written by role."""

    study: Any
    best_options: dict
    best_value: float
    paper_value: float | None
    files: dict[str, Path]


def options_for(spec: TuneSpec, values: Mapping[str, float]) -> dict:
    """Registry options of one proposal: the spec's options, then each searched value (times
    the preset's value for ``scale = "preset"``)."""
    out = dict(spec.options)
    for p in spec.space:
        v = float(values[p.name])
        out[p.name] = v if p.preset is None else (np.asarray(p.preset, float) * v).tolist()
    return out


def _paper_point(spec: TuneSpec) -> dict[str, float] | None:
    preset = preset_values(spec.controller, spec.plant)
    point = {}
    for p in spec.space:
        v = 1.0 if p.preset is not None else preset.get(p.name)
        if v is None or np.ndim(v) or not p.low <= float(v) <= p.high:
            return None
        point[p.name] = float(v)
    return point


def _distributions(space: tuple[Param, ...]) -> dict:
    from optuna.distributions import FloatDistribution

    return {p.name: FloatDistribution(p.low, p.high, log=p.log) for p in space}


def _tasks(spec: TuneSpec, proposals: list[dict]) -> tuple[list, list[tuple]]:
    """Every (proposal, scenario, chunk) as an engine task, and its (proposal, scenario) label."""
    calls, labels = [], []
    for i, options in enumerate(proposals):
        for s, scenario in enumerate(spec.scenarios):
            tuned = dataclasses.replace(scenario, options={spec.controller: options})
            for chunk in plan_chunks(tuned):
                calls.append(chunk_call(tuned, chunk))
                labels.append((i, s))
    return calls, labels


def objective(spec: TuneSpec, per_scenario: list[dict[str, np.ndarray]]) -> float:
    """Weighted sum of each metric's mean over the scenarios that measure it."""
    total = 0.0
    for metric, weight in spec.weights.items():
        means = [float(np.mean(m[metric])) for m in per_scenario if metric in m]
        total += weight * float(np.mean(means))
    return total


def _evaluate(spec: TuneSpec, proposals: list[dict], engine: Any) -> list[float]:
    calls, labels = _tasks(spec, proposals)
    parts: dict[tuple[int, int], list[tuple[int, dict]]] = {}
    for k, arrays in engine.map(calls[0][0], [args for _, args in calls]):
        parts.setdefault(labels[k], []).append((k, arrays))
    values = []
    for i in range(len(proposals)):
        per_scenario = []
        for s, scenario in enumerate(spec.scenarios):
            chunks = [a for _, a in sorted(parts[(i, s)], key=lambda p: p[0])]
            per_scenario.append({m: np.concatenate([c[m] for c in chunks]) for m in metric_names(scenario)})
        values.append(objective(spec, per_scenario))
    return values


def _study(spec: TuneSpec) -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=spec.seed))
    paper = _paper_point(spec)
    if paper is not None:
        study.enqueue_trial(paper, user_attrs={"label": "paper's hand tuning"})
    return study


def _search(spec: TuneSpec, engine: Any, report: Any) -> Any:
    from optuna.trial import TrialState

    study = _study(spec)
    dists = _distributions(spec.space)
    while len(study.trials) < spec.trials:
        asked = [study.ask(dists) for _ in range(min(spec.parallel, spec.trials - len(study.trials)))]
        values = _evaluate(spec, [options_for(spec, t.params) for t in asked], engine)
        for trial, value in zip(asked, values):
            if np.isfinite(value):
                study.tell(trial, value)
            else:  # a diverged run: failed, not a minimum
                study.tell(trial, state=TrialState.FAIL)
            report(f"trial {trial.number}: objective {value:.6g} {trial.params}")
    return study


def history_table(study: Any) -> Table:
    """Every proposal: its number, objective, state and parameters."""
    names = sorted({k for t in study.trials for k in t.params})
    rows = [
        {
            "trial": t.number,
            "objective": float("nan") if t.value is None else t.value,
            "state": t.state.name,
            "label": t.user_attrs.get("label", ""),
            **{k: t.params.get(k, float("nan")) for k in names},
        }
        for t in study.trials
    ]
    columns = [
        Column("trial"),
        Column("objective"),
        Column("state"),
        Column("label"),
        *(Column(k) for k in names),
    ]
    return Table(columns, rows, "tuning history")


def _plots(study: Any, out: Path) -> dict[str, Path]:
    from optuna.visualization import matplotlib as optuna_plots

    files = {}
    with warnings.catch_warnings():  # optuna marks its matplotlib backend experimental
        warnings.simplefilter("ignore")
        ax = optuna_plots.plot_optimization_history(study)
        files["history_png"] = save_figure(ax.figure, out / "history.png", dpi=110, bbox_inches="tight")
        complete = [t for t in study.trials if t.value is not None]
        if len(complete) >= 2 and len(study.best_trial.params) >= 1:
            ax = optuna_plots.plot_param_importances(study)
            files["importances_png"] = save_figure(
                ax.figure, out / "importances.png", dpi=110, bbox_inches="tight"
            )
    return files


def run_tune(
    spec: TuneSpec,
    out: str | Path,
    engine: EngineOptions | None = None,
    report: Any = print,
    plots: bool = True,
    force: bool = False,
    yes: bool = False,
) -> TuneResult:
    """Search ``spec`` on the engine; write ``best.json`` (a preset file), ``history.csv`` and,
    with ``plots``, Optuna's history and parameter-importance plots into ``out``. The folder is
    held by the folder guard for the whole search and filled as a whole at the end (a second
    run into it is refused; ``force`` writes beside foreign files, which are kept). A search over
    the tick budget of the sweeps is refused up front unless ``yes``."""
    within_budget(tune_ticks(spec), TICK_BUDGET, "controller ticks", confirmed=yes, how="pass --yes")
    out = Path(out)
    manifest = {"kind": "tune", "trials": spec.trials, "seed": spec.seed}
    with results_folder(out, "tune", manifest, staged=True, force=force) as guard:
        with open_engine(engine or EngineOptions()) as eng:
            study = _search(spec, eng, report)
        _check_completed(study, spec)
        best = options_for(spec, study.best_trial.params)
        written = _write_tune(spec, study, best, guard.path, plots)
    files = {role: out / path.name for role, path in written.items()}
    paper = [t.value for t in study.trials if t.user_attrs.get("label") and t.value is not None]
    return TuneResult(study, best, float(study.best_value), paper[0] if paper else None, files)


def tune_ticks(spec: TuneSpec) -> float:
    """How many controller ticks the search runs: every proposal on every scenario."""
    return float(spec.trials) * sum(spec_ticks(s) for s in spec.scenarios)


def _check_completed(study: Any, spec: TuneSpec) -> None:
    """Optuna's best trial needs one finite objective; say why there is none in the user's terms."""
    from optuna.trial import TrialState

    if not any(t.state == TrialState.COMPLETE for t in study.trials):
        raise ModelError(
            f"fgai tune: none of the {len(study.trials)} proposal(s) gave a finite objective: each run "
            f"diverged or its weighted metrics ({', '.join(spec.weights)}) were NaN (a metric with "
            "no value, e.g. the overshoot of a zero step); narrow [space], change [weights], "
            "or raise trials"
        )


def _write_tune(spec: TuneSpec, study: Any, best: dict, where: Path, plots: bool) -> dict[str, Path]:
    source = f"fgai tune: best of {len(study.trials)} proposals, objective {study.best_value:.6g}"
    files = {
        "best": write_config(where / "best.json", Config(spec.controller, spec.plant, best, source)),
        "history": write_text(where / "history.csv", history_table(study).csv()),
    }
    if plots:
        files.update(_plots(study, where))
    return files
