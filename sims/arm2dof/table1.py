"""The paper's Table I: AIC and u-AIC reaching tasks on the 2-DOF arm, with and without
a collision, on the authors' fixed goal and collision draws.

Each controller runs its collision and no-collision trials as one batch (durations 0 mean
no blocking), and only streaming accumulators are kept (O(B) memory), so the whole table
is two array programs of 20 000 ticks.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from factorgraph_ai.files import write_text
from factorgraph_ai.models import CONTROLLERS, DEFAULT_PREDICTION, UAIC, make_controller

from ..claims import Claim, judge, not_comparable
from ..metrics import MetricAccumulator, table_row
from ..run_scope import offer_trials
from ..table import Column, Table
from .simulate import simulate
from .trials import load_trial_pair

if TYPE_CHECKING:
    from factorgraph_ai.models import AIC

ROWS = ("AIC", "u-AIC", "AIC + coll.", "u-AIC + coll.")
METRICS = ("e_ss", "t_s", "os", "rmse")
UNITS = {"e_ss": "rad", "t_s": "s", "os": "%", "rmse": "rad"}

#: Table I of the paper (e_ss and RMSE in rad, t_s in s, os in percent)
PAPER = {
    "AIC": {"e_ss": 2.82e-05, "t_s": 3.70, "os": 0.12, "rmse": 0.042},
    "u-AIC": {"e_ss": 0.0058, "t_s": 5.15, "os": 8.44, "rmse": 4.43e-4},
    "AIC + coll.": {"e_ss": 6.07e-05, "t_s": 5.04, "os": 43.90, "rmse": 0.1695},
    "u-AIC + coll.": {"e_ss": 0.0053, "t_s": 5.86, "os": 11.65, "rmse": 4.92e-04},
}

T_RUN, DT = 20.0, 1e-3


#: Table I's row labels -> registry names of the controllers.
_REGISTRY_NAME = {CONTROLLERS[name].title: name for name in ("aic", "uaic")}


def table1_controller(
    kind: str,
    variant: str,
    prediction: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> AIC | UAIC:
    """The controller of a Table I row label ("AIC", "u-AIC"), tuned for the 2-DOF arm.

    ``prediction`` (paper variant only) picks how its prediction step is read (None: the
    default); ``options`` maps a registry name ("aic", "uaic") to registry options over its
    preset (``--set``, ``--config`` or a preset file from ``fgai tune``)."""
    name = _REGISTRY_NAME[kind]
    given = dict((options or {}).get(name, {}))
    if name == "uaic":
        given.setdefault("variant", variant)
        if prediction is not None:
            given.setdefault("prediction", prediction)
    return make_controller(name, "arm2dof", **given)


def _row_draws(trials: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The goals, collision starts and durations of both rows of a controller as one batch
    of 2n trials (no collision first, durations 0), and n."""
    free, coll = load_trial_pair()
    n = min(trials, len(free["goal"]))
    goal = np.concatenate([free["goal"][:n], coll["goal"][:n]])
    start = np.concatenate([np.zeros(n), coll["collision_start"][:n]])
    duration = np.concatenate([np.zeros(n), coll["collision_duration"][:n]])
    return goal, start, duration, n


def _carry_integral(controller: UAIC, n: int, run: dict) -> None:
    """A first pass from zero integrals; then each trial starts from the integral its
    predecessor in the same row ended with (the first trial of a row from zero)."""
    simulate(controller, **run)
    final = controller.integral.copy()
    carried = np.zeros_like(final)
    for row in (slice(0, n), slice(n, 2 * n)):  # each row of the table is its own run of the script
        carried[row][1:] = final[row][:-1]
    controller.integral0 = carried


def run_controller(
    kind: str,
    trials: int,
    variant: str = "matlab",
    plant: str = "analytic",
    seed: int = 0,
    progress: bool = False,
    T: float = T_RUN,
    carry_integral: bool | None = None,
    settling_band: str = "step",
    prediction: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> tuple[dict, dict, int]:
    """Both rows of one controller (without and with collision) as one batch: the rows'
    :func:`~factorgraph_ai.sims.metrics.table_row` and the trials per row.

    ``carry_integral`` (default: on for the u-AIC, in both variants, so that they share the
    protocol and differ only in their equations) follows the authors' Table I script
    (matlab/statistical_analysis.m), which sets the integral to zero once per row and
    never resets it, so each trial starts with the integral the previous trial ended with.
    A trial's final integral barely depends on its start (at most 1.6e-3 here), so two
    batched passes give it: the first finds each trial's final integral from zero, the
    second starts trial k with trial k-1's. ``options``: see :func:`table1_controller`."""
    rows, n = _controller_rows(
        kind, trials, variant, plant, seed, progress, T, carry_integral, (settling_band,), prediction, options
    )
    free, collided = rows[settling_band]
    return free, collided, n


def _controller_rows(
    kind: str,
    trials: int,
    variant: str,
    plant: str,
    seed: int,
    progress: bool,
    T: float,
    carry_integral: bool | None,
    bands: tuple[str, ...],
    prediction: str | None,
    options: Mapping[str, Mapping[str, Any]] | None,
) -> tuple[dict[str, tuple[dict, dict]], int]:
    """:func:`run_controller` for several settling bands at once: one accumulator per band
    reads the same simulated trials, so a second band costs no second run."""
    goal, start, duration, n = _row_draws(trials)
    if carry_integral is None:
        carry_integral = kind == "u-AIC"
    controller = table1_controller(kind, variant, prediction, options)
    run: dict[str, Any] = (
        dict(  # what both passes share: the batch of both rows, streamed (no per-tick record)
            plant=plant,
            goal=goal,
            T=T,
            dt=DT,
            collision=(start, duration),
            seed=seed,
            record=False,
            progress=progress,
        )
    )
    if carry_integral:
        _carry_integral(controller, n, run)
    accs = {band: MetricAccumulator(goal, start, T=T, band=band) for band in dict.fromkeys(bands)}
    simulate(controller, accumulators=list(accs.values()), **run)
    rows = {}
    for band, acc in accs.items():
        per_trial = acc.result()
        draws = {"goal": goal, "collision_start": start, "collision_duration": duration}
        offer_trials(f"{kind}/{band}", {**draws, **per_trial})  # fgai table1 --save
        free, collided = _split_rows(per_trial, n)
        rows[band] = (table_row(free), table_row(collided))
    return rows, n


def _split_rows(per_trial: dict, n: int) -> tuple[dict, dict]:
    """The per-trial metrics of the batch as its two rows: trials [0, n) and [n, 2n)."""
    first = {k: np.asarray(v)[:n] for k, v in per_trial.items()}
    second = {k: np.asarray(v)[n:] for k, v in per_trial.items()}
    return first, second


def run_table1(
    trials: int = 100,
    variant: str = "matlab",
    plant: str = "analytic",
    seed: int = 0,
    progress: bool = False,
    carry_integral: bool = True,
    settling_band: str = "step",
    prediction: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict:
    """All four rows, the paper's values beside them, and the wall time; ``options`` tunes
    the controllers (see :func:`table1_controller`)."""
    settings = dict(variant=variant, plant=plant, seed=seed, progress=progress, prediction=prediction)
    tables = run_table1_bands(trials, (settling_band,), carry_integral, options, **settings)
    return tables[settling_band]


#: run_table1_bands' settings and their defaults (run_table1's).
_SETTINGS = dict(variant="matlab", plant="analytic", seed=0, progress=False, prediction=None)


def run_table1_bands(
    trials: int = 100,
    bands: tuple[str, ...] = ("step", "peak"),
    carry_integral: bool = True,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    **settings: Any,
) -> dict[str, dict]:
    """:func:`run_table1` under each settling band of ``bands``, by band, from one run of the
    trials (each band's table equals ``run_table1(..., settling_band=band)``; their
    ``seconds`` is the shared run's); ``settings``: variant, plant, seed, progress, prediction."""
    start = time.perf_counter()
    unknown = set(settings) - set(_SETTINGS)
    if unknown:
        raise TypeError(f"run_table1_bands: unknown settings {sorted(unknown)}; known: {sorted(_SETTINGS)}")
    s = {**_SETTINGS, **settings}
    by_band: dict[str, dict] = {band: {} for band in bands}
    n = trials
    for kind in ("AIC", "u-AIC"):
        rows, n = _controller_rows(
            kind, trials, s["variant"], s["plant"], s["seed"], s["progress"], T_RUN,
            None if carry_integral else False, tuple(bands), s["prediction"], options,
        )  # fmt: skip
        for band, (free, coll) in rows.items():
            by_band[band][kind], by_band[band][kind + " + coll."] = free, coll
    seconds = time.perf_counter() - start
    return {
        band: _table(rows, n, s, carry_integral, band, options, seconds) for band, rows in by_band.items()
    }


def _table(
    rows: dict, n: int, s: dict, carry_integral: bool, band: str, options: Mapping | None, seconds: float
) -> dict:
    """One band's Table I record."""
    ordered = {name: {m: rows[name][m] for m in METRICS} for name in ROWS}
    settled = {name: rows[name]["n_settled"] for name in ROWS}
    return {
        "rows": ordered,
        "paper": PAPER,
        "trials": n,
        "variant": s["variant"],
        "prediction": _prediction_used(s["variant"], s["prediction"]),
        "plant": s["plant"],
        "seed": s["seed"],
        "integral_carried_between_trials": bool(carry_integral),
        "settling_band": band,
        "options": {name: dict(o) for name, o in (options or {}).items()},
        "settled": settled,
        "seconds": seconds,
    }


def _prediction_used(variant: str, prediction: str | None) -> str | None:
    """How the u-AIC read its prediction step: the paper variant's reading, None for the MATLAB variant."""
    if variant != "paper":
        return None
    return prediction if prediction is not None else DEFAULT_PREDICTION


def relative_difference(ours: float, paper: float) -> float:
    return (ours - paper) / abs(paper)


def _diff_cell(value: Any) -> str:
    """A difference in percent, or a pre-formatted cell (the value and its footnote mark)."""
    return value if isinstance(value, str) else f"{value:+.1f}"


def table1_table(result: dict, marks: Mapping[tuple[str, str], str] | None = None) -> Table:
    """Table I as a :class:`Table`: per metric our value, the paper's and the difference in percent.
    ``marks`` maps (row, metric) to a footnote mark written after that difference (markdown)."""
    columns = [Column("row")]
    for m in METRICS:
        columns += [
            Column(m, unit=UNITS[m]),
            Column(f"{m}_paper", f"{m} paper", UNITS[m]),
            Column(f"{m}_diff", f"{m} diff", "%", format=_diff_cell),
        ]
    rows = []
    for name in ROWS:
        row: dict[str, Any] = {"row": name}
        for m in METRICS:
            ours, paper = result["rows"][name][m], result["paper"][name][m]
            diff = 100 * relative_difference(ours, paper)
            mark = (marks or {}).get((name, m))
            row.update({m: ours, f"{m}_paper": paper, f"{m}_diff": f"{diff:+.1f} {mark}" if mark else diff})
        rows.append(row)
    variant = result["variant"] + (f" ({result['prediction']})" if result.get("prediction") else "")
    title = (
        f"Table I: {result['trials']} trials per row, variant {variant}, plant {result['plant']}, "
        f"{result['seconds']:.1f} s"
    )
    return Table(columns, rows, title)


#: A Table I cell further than this from the paper's (relative) gets a note saying why.
GAP = 0.10
#: Cells whose gap docs/reproduction.md explains: (row, metric) -> the cause.
GAP_CAUSES = {
    ("AIC + coll.", "rmse"): "the paper's cell matches joint 1's RMSE alone, while every other RMSE cell "
    "(and this table) is the mean over both joints; the authors' own script gives about 0.12 too "
    "(docs/reproduction.md)",
}
#: Cells so close to zero that they are compared in absolute terms: (row, metric) -> (tolerance, unit).
TINY_CELLS = {("AIC", "os"): (0.1, "percentage points"), ("AIC + coll.", "e_ss"): (1e-4, "rad")}


def _gap_cause(result: dict, row: str, metric: str) -> str:
    ours, paper = result["rows"][row][metric], result["paper"][row][metric]
    if (row, metric) in TINY_CELLS:
        tol, unit = TINY_CELLS[(row, metric)]
        within = "within" if abs(ours - paper) <= tol else "outside"
        return (
            f"a number this close to zero is compared in absolute terms: {abs(ours - paper):.2g} {unit} "
            f"from the paper's, {within} the {tol:g} {unit} allowed (docs/reproduction.md)"
        )
    if (row, metric) in GAP_CAUSES:
        return GAP_CAUSES[(row, metric)]
    if result["trials"] < PAPER_TRIALS:
        return f"{result['trials']} trials per row, not the paper's {PAPER_TRIALS}: not comparable"
    return "not explained: no cause is known for this gap"


def gap_notes(result: dict) -> list[tuple[str, str, float, str]]:
    """Every cell more than :data:`GAP` from the paper's: (row, metric, difference in %, its cause)."""
    notes = []
    for row in ROWS:
        for m in METRICS:
            diff = relative_difference(result["rows"][row][m], result["paper"][row][m])
            if abs(diff) > GAP:
                notes.append((row, m, 100 * diff, _gap_cause(result, row, m)))
    return notes


def format_table(result: dict) -> str:
    return table1_table(result).text()


#: Trials per row of the paper's Table I: with fewer, the claims are measured but not comparable.
PAPER_TRIALS = 100


def _judged(
    result: dict, statement: str, passed: bool, measured: str, criterion: str, **values: Any
) -> Claim:
    """A Table I claim: judged on the paper's 100 trials per row, not comparable on fewer."""
    if result["trials"] < PAPER_TRIALS:
        cause = f"{result['trials']} trials per row, not the paper's {PAPER_TRIALS}"
        return not_comparable(statement, cause, measured=measured, criterion=criterion, values=values)
    return judge(statement, passed, measured, criterion, values=values)


def claims(result: dict) -> list[Claim]:
    """The paper's claims on Table I, measured (see :mod:`factorgraph_ai.sims.claims`)."""
    r = result["rows"]
    out = []
    for suffix in ("", " + coll."):
        ratio = r["AIC" + suffix]["rmse"] / r["u-AIC" + suffix]["rmse"]
        text = f"AIC RMSE >= 50 x u-AIC RMSE{suffix or ' (no collision)'}"
        out.append(_judged(result, text, ratio >= 50, f"AIC / u-AIC = {ratio:.3g}", ">= 50", ratio=ratio))
    ratio = r["AIC + coll."]["os"] / max(r["u-AIC + coll."]["os"], 1e-12)
    text = "AIC overshoot after a collision >= 3 x the u-AIC's"
    out.append(_judged(result, text, ratio >= 3, f"AIC / u-AIC = {ratio:.3g}", ">= 3", ratio=ratio))
    for suffix in ("", " + coll."):
        a, u = r["AIC" + suffix]["e_ss"], r["u-AIC" + suffix]["e_ss"]
        text = f"AIC has the lower e_ss{suffix or ' (no collision)'}"
        measured = f"u-AIC / AIC = {u / a:.3g}"
        out.append(_judged(result, text, a < u, measured, "> 1", ratio=u / a))
    return out


def format_claims(result: dict) -> str:
    return "\n".join(f"  {c.text()}" for c in claims(result))


def settling_bands(step: dict, peak: dict) -> tuple[Table, str]:
    """Table I's t_s under both settling bands (``step``: a run with the default band, ``peak``:
    the same with ``settling_band="peak"``), and a sentence saying which band the paper's follow."""
    rows = list(step["rows"])
    columns = [
        Column("row"),
        Column("step", "t_s, step band (default)", "s"),
        Column("settled_step", "settled, step band"),
        Column("peak", "t_s, peak band", "s"),
        Column("settled_peak", "settled, peak band"),
        Column("paper", "t_s paper", "s"),
    ]
    cells = [
        {
            "row": r,
            "step": step["rows"][r]["t_s"],
            "settled_step": f"{step['settled'][r]} / {step['trials']}",
            "peak": peak["rows"][r]["t_s"],
            "settled_peak": f"{peak['settled'][r]} / {peak['trials']}",
            "paper": step["paper"][r]["t_s"],
        }
        for r in rows
    ]
    worst = {
        band: max(abs(result["rows"][r]["t_s"] / step["paper"][r]["t_s"] - 1) for r in rows)
        for band, result in (("step", step), ("peak", peak))
    }
    follows = min(worst, key=lambda band: worst[band])
    other = "peak" if follows == "step" else "step"
    finding = (
        f"The paper's t_s follow the **{follows}** band: its largest difference from the paper is "
        f"{100 * worst[follows]:.2f} % (the {other} band's {100 * worst[other]:.2f} %)."
    )
    return Table(columns, cells, "Settling time under both bands"), finding


def write_csv(result: dict, path: str | os.PathLike) -> None:
    write_text(path, table1_table(result).csv())
