"""What a sweep writes: every trial (CSV or Parquet), the summary (quantiles of each metric
per controller, CSV and markdown), and two figures (the distribution of each metric per
controller; each metric against the model error)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from factorgraph_ai.files import atomic_path, save_figure, write_text

from ..table import Column, Table
from .arm import ARM_METRICS
from .panda_runs import PANDA_METRICS
from .spec import SweepSpec

__all__ = ["metric_names", "trial_table", "summary_table", "write_outputs", "QUANTILES"]

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
ERROR_COLUMNS = ("mass_error_pct", "inertia_error_pct", "friction_error_pct")


def metric_names(spec: SweepSpec) -> tuple[str, ...]:
    """The metrics a spec's trials yield, names from the vocabulary."""
    return ARM_METRICS if spec.plant == "arm2dof" else PANDA_METRICS[str(spec.experiment)]


def _cell(value: np.generic) -> object:
    return int(value) if np.issubdtype(type(value), np.integer) else value.item()


def trial_table(trials: Mapping[str, np.ndarray]) -> Table:
    """Every trial as a row: the controller, the trial id, the drawn columns, the metrics."""
    keys = ["controller", "trial", *(k for k in trials if k not in ("controller", "trial"))]
    n = len(trials["trial"])
    rows = [{k: _cell(trials[k][i]) for k in keys} for i in range(n)]
    return Table([Column(k) for k in keys], rows, "every trial")


def summary_table(spec: SweepSpec, trials: Mapping[str, np.ndarray]) -> Table:
    """Per controller and metric: the mean, the quantiles of :data:`QUANTILES` and the count
    of finite values (a metric may be NaN for a trial, e.g. the overshoot of a zero step)."""
    qs = [f"p{round(100 * q):02d}" for q in QUANTILES]
    rows = []
    for name in spec.controllers:
        mine = trials["controller"] == name
        for metric in metric_names(spec):
            values = trials[metric][mine]
            values = values[np.isfinite(values)]
            stats = np.quantile(values, QUANTILES) if values.size else np.full(len(QUANTILES), np.nan)
            mean = float(np.mean(values)) if values.size else float("nan")
            rows.append(
                {
                    "controller": name,
                    "metric": metric,
                    "n": int(values.size),
                    "mean": mean,
                    **dict(zip(qs, stats.tolist())),
                }
            )
    columns = [Column("controller"), Column("metric"), Column("n"), Column("mean"), *(Column(q) for q in qs)]
    return Table(columns, rows, f"summary of {spec.trials} trials per controller")


def _write_trials(spec: SweepSpec, trials: Mapping[str, np.ndarray], out: Path) -> Path:
    if spec.format == "csv":
        return write_text(out / "trials.csv", trial_table(trials).csv())
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = out / "trials.parquet"
    with atomic_path(path) as tmp:
        pq.write_table(pa.table({k: np.asarray(v) for k, v in trials.items()}), tmp)
    return path


def _figure_grid(n: int, width: float = 3.2, height: float = 2.6):
    from matplotlib.figure import Figure

    cols = min(n, 4)
    rows = -(-n // cols)
    fig = Figure(figsize=(width * cols, height * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes


def draw_distributions(spec: SweepSpec, trials: Mapping[str, np.ndarray], path: Path) -> Path:
    """One panel per metric: a box per controller (whiskers at the 5th and 95th percentiles)."""
    from ..metrics import METRICS

    metrics = metric_names(spec)
    fig, axes = _figure_grid(len(metrics))
    for ax, metric in zip(axes, metrics):
        data = [
            trials[metric][(trials["controller"] == c) & np.isfinite(trials[metric])]
            for c in spec.controllers
        ]
        ax.boxplot(data, tick_labels=list(spec.controllers), whis=(5, 95), showfliers=False)
        unit = METRICS[metric].unit
        ax.set_title(f"{metric} [{unit}]" if unit else metric, fontsize=9)
    fig.suptitle(f"{spec.plant}: {spec.trials} trials per controller")
    return save_figure(fig, path, dpi=110)


def draw_against_error(spec: SweepSpec, trials: Mapping[str, np.ndarray], path: Path, error: str) -> Path:
    """One panel per metric: every trial against its model error, a colour per controller."""
    metrics = metric_names(spec)
    fig, axes = _figure_grid(len(metrics))
    for ax, metric in zip(axes, metrics):
        for name in spec.controllers:
            mine = trials["controller"] == name
            ax.plot(trials[error][mine], trials[metric][mine], ".", ms=3, alpha=0.6, label=name)
        ax.set_title(metric, fontsize=9)
        ax.set_xlabel(error.replace("_", " "), fontsize=8)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{spec.plant}: metrics against the model error")
    return save_figure(fig, path, dpi=110)


def _varied_error(trials: Mapping[str, np.ndarray]) -> str | None:
    """The model-error column that varies the most (None if the sweep has no model error)."""
    spreads = {c: float(np.ptp(trials[c])) for c in ERROR_COLUMNS if c in trials}
    best = max(spreads, key=lambda c: spreads[c], default=None)
    return best if best is not None and spreads[best] > 0 else None


def write_outputs(
    spec: SweepSpec, trials: Mapping[str, np.ndarray], out: Path, figures: bool | Path = True
) -> dict:
    """Write the trials, the summary and the figures into ``out`` (``figures``: False for none,
    or a folder of their own); their paths by role."""
    summary = summary_table(spec, trials)
    files = {
        "trials": _write_trials(spec, trials, out),
        "summary": write_text(out / "summary.csv", summary.csv()),
        "summary_md": write_text(out / "summary.md", summary.markdown() + "\n"),
    }
    if figures is not False:
        where = out if figures is True else Path(figures)
        files["distributions"] = draw_distributions(spec, trials, where / "distributions.png")
        error = _varied_error(trials)
        if error is not None:
            files["model_error"] = draw_against_error(spec, trials, where / "model_error.png", error)
    return files
