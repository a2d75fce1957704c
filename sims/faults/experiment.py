"""``run_faults``: false alarms on the healthy Table I trials, detection, isolation and recovery
on injected faults, for the AIC and the u-AIC with the same threshold rule.

Each controller runs three batches over the same scenarios: recovery by exclusion (with the
reduced-model bank, which gives detection, isolation and the false alarms), no recovery
(the faulty sensor left in; its recorded moving sums also give the delay / false-alarm
curve), and precision learning.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

import numpy as np

from factorgraph_ai import ModelError
from factorgraph_ai.checks import number

from ..arm2dof.trials import load_trials
from ..claims import Claim, judge
from ..table import Column, Table
from .counting import counts
from .detect import FALSE_ALARM_RATE
from .figures import delay_curve
from .goals import GOALS, make_schedule
from .loop import LoopResult, Part, Scenario, run_batch, run_batches
from .rules import RULES, rethreshold, rule_window, window_sweep
from .setup import UAIC_VARIANT, arm_rig, label
from .spec import Fault
from .supervisor import CONFIRM_TIME
from .supervisor import RULES as ISOLATION_RULES

PLANTS = ("analytic", "mujoco", "panda")
CONTROLLERS = ("AIC", "u-AIC")
#: the three runs of each controller: recovery by exclusion, none, precision learning
RUNS = ("exclude", "none", "precision-learning")
#: the faults of the experiment: every kind on every sensor it applies to
FAULTS = {
    "encoder": ("stuck", "dropout", "bias", "drift", "noise"),
    "camera": ("occlusion", "dropout", "bias", "drift", "noise"),
}
#: onsets are drawn uniformly here (s): the arm is still moving after the goal step at t = 0
ONSET_RANGE = (0.5, 2.5)


def healthy_scenarios(trials: int) -> list[Scenario]:
    """The Table I trials' goals, without and with their collisions, and no fault."""
    free, coll = load_trials(collision=False), load_trials(collision=True)
    out = [Scenario(tuple(free["goal"][k]), name=f"healthy {k + 1}") for k in range(trials)]
    for k in range(trials):
        blocked = (float(coll["collision_start"][k]), float(coll["collision_duration"][k]))
        out.append(Scenario(tuple(coll["goal"][k]), blocked, name=f"healthy + coll. {k + 1}"))
    return out


def fault_scenarios(draws: int, seed: int) -> list[Scenario]:
    """Every kind on each encoder joint and on the camera, ``draws`` times, at random goals
    (uniform in [-1.57, 1.57]^2, as Table I's) and random onsets in ONSET_RANGE."""
    rng = np.random.default_rng(seed)
    targets = [("encoder", 1), ("encoder", 2), ("camera", None)]
    out = []
    for _ in range(draws):
        for sensor, joint in targets:
            for kind in FAULTS[sensor]:
                fault = Fault(sensor, joint, kind, at=float(np.round(rng.uniform(*ONSET_RANGE), 3)))
                goal = tuple(np.round(rng.uniform(-1.57, 1.57, 2), 4))
                out.append(Scenario(goal, faults=(fault,), name=fault.label))
    return out


def _truth(scenarios: list[Scenario], cands: list) -> np.ndarray:
    """The candidate index each scenario's fault is on (-1: healthy)."""
    index = {c: k for k, c in enumerate(cands)}
    out = []
    for s in scenarios:
        f = s.faults[0] if s.faults else None
        out.append(-1 if f is None else index[(f.sensor, None if f.joint is None else f.joint - 1)])
    return np.array(out)


def _row(runs: dict[str, LoopResult], truth: np.ndarray, onset: np.ndarray, setting: dict) -> dict:
    """One controller's row of the results table (counting.py), with its goal and rule."""
    main = runs["exclude"]
    faulty = truth >= 0
    row = counts(main.supervisor, truth, onset)
    del row["_detected"], row["_isolated"]
    row.update(
        rmse_after_fault=float(np.nanmean(main.rmse_after_onset[faulty])),
        rmse_after_fault_no_recovery=float(np.nanmean(runs["none"].rmse_after_onset[faulty])),
        rmse_after_fault_precision_learning=float(
            np.nanmean(runs["precision-learning"].rmse_after_onset[faulty])
        ),
        lost_observability=int(main.unobservable.sum()),
        lost_observability_precision_learning=int(runs["precision-learning"].unobservable.sum()),
        false_alarm_times_s=sorted(round(t, 3) for b in np.flatnonzero(~faulty) for t in main.alarm_times[b]),
        goal=setting["goal"],
        rule=setting["rule"],
    )
    return row


def _scenario_rows(
    scenarios: list[Scenario], results: dict, truth: np.ndarray, onset: np.ndarray
) -> list[dict]:
    flags = {}
    for kind, runs in results.items():
        c = counts(runs["exclude"].supervisor, truth, onset)
        flags[kind] = (c["_detected"], c["_isolated"])
    out = []
    for b, s in enumerate(scenarios):
        row: dict = {"name": s.name, "goal": list(s.goal), "collision": list(s.collision)}
        row["fault"] = asdict(s.faults[0]) if s.faults else None
        for kind, runs in results.items():
            main = runs["exclude"]
            blamed = int(main.blamed[b])
            sup = main.supervisor
            row[kind] = {
                "alarms": int(main.alarms[b]),
                "detected_at_s": _finite(main.detected_at[b]),
                "isolated_as": label(main.candidates[blamed]) if blamed >= 0 else None,
                "isolated_correctly": bool(flags[kind][1][b]),
                "isolated_by": ISOLATION_RULES[sup.blamed_rule[b]] if blamed >= 0 else None,
                "isolated_at_s": _finite(sup.isolated_at[b]),
                "excluded": label(main.candidates[int(main.excluded[b])]) if main.excluded[b] >= 0 else None,
                "put_back": label(main.candidates[int(sup.revised[b])]) if sup.revised[b] >= 0 else None,
                "first_alarms_s": [round(t, 3) for t in main.alarm_times[b][:3]],
                "rmse_after_fault": _finite(main.rmse_after_onset[b]),
                "rmse_after_fault_no_recovery": _finite(runs["none"].rmse_after_onset[b]),
            }
        out.append(row)
    return out


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _check_plant(plant: str) -> None:
    if plant not in PLANTS:
        raise ModelError(f"unknown plant '{plant}'; choose from {', '.join(PLANTS)}")


def panda_scenarios(healthy: int, draws: int, seed: int) -> list[Scenario]:
    """The Panda: holding the start pose, and goal steps of up to 0.3 rad on joints 1-4 from
    it; every kind on the encoders of joints 1 and 4 and on the flange camera, onsets in
    [0.5, 1.5] s. (Joint 7 turns the flange about its own axis: no camera can replace its
    encoder, so it is not a fault target.)"""
    from .panda_rig import POSE

    rng = np.random.default_rng(seed)

    def goal() -> tuple[float, ...]:
        return tuple(np.round(POSE + np.r_[rng.uniform(-0.3, 0.3, 4), np.zeros(3)], 4))

    out = [Scenario(tuple(POSE), name="healthy hold")]
    out += [Scenario(goal(), name=f"healthy step {k + 1}") for k in range(healthy - 1)]
    for _ in range(draws):
        for sensor, joint in (("encoder", 1), ("encoder", 4), ("camera", None)):
            for kind in FAULTS[sensor]:
                fault = Fault(sensor, joint, kind, at=float(np.round(rng.uniform(0.5, 1.5), 3)))
                out.append(Scenario(goal(), faults=(fault,), name=fault.label))
    return out


def _setup(
    plant: str, quick: bool, seed: int, T: float | None, camera: str
) -> tuple[object, list[Scenario], float]:
    """The rig, the scenarios and the run length of a plant's experiment."""
    if T is not None:  # 0 must not fall back to the default length, nor NaN run forever
        T = number(T, "T (run length, s)", 0.0, 3600.0, low_open=True)
    if plant == "panda":
        from .panda_rig import panda_rig

        return (
            panda_rig(camera),
            panda_scenarios(2 if quick else 4, 1, seed),
            (2.0 if quick else 3.0) if T is None else T,
        )
    scenarios = healthy_scenarios(1 if quick else 8) + fault_scenarios(1 if quick else 2, seed)
    return arm_rig(plant, camera), scenarios, (3.5 if quick else 6.0) if T is None else float(T)


def run_faults(
    plant: str = "analytic",
    seed: int = 0,
    quick: bool = False,
    T: float | None = None,
    window: int | None = None,
    rate: float = FALSE_ALARM_RATE,
    variant: str = UAIC_VARIANT,
    goal: str = "reference",
    rule: str = "per-tick",
    duration: float | None = None,
    confirm: float = CONFIRM_TIME,
    camera: str = "planar",
) -> dict:
    """The fault experiment (see the module docstring); the JSON of ``fgai faults --json``.

    ``goal``: ``"reference"`` (a minimum-jerk reference of ``duration`` s, default 1 s on the
    arm, 2 s on the Panda: the claims are judged on it) or ``"step"`` (Table I's steps: the
    stress test); ``rule``: ``"per-tick"`` or ``"moving-sum"`` (``window`` ticks, default 50);
    ``confirm``: how long an isolation holds before recovery acts (s); ``camera``: CAMERAS."""
    results = run_fault_goals(
        plant, seed, (goal,), quick, T, window, rate, variant, rule, duration, confirm, camera
    )
    return results[goal]


def run_fault_goals(
    plant: str = "analytic",
    seed: int = 0,
    goals: Sequence[str] = GOALS,
    quick: bool = False,
    T: float | None = None,
    window: int | None = None,
    rate: float = FALSE_ALARM_RATE,
    variant: str = UAIC_VARIANT,
    rule: str = "per-tick",
    duration: float | None = None,
    confirm: float = CONFIRM_TIME,
    camera: str = "planar",
) -> dict[str, dict]:
    """:func:`run_faults` for each goal schedule of ``goals``, its result by goal: every run of a
    controller (each schedule's exclusion, no recovery and precision learning) ticks in one
    batch, and each result is the one :func:`run_faults` gives for that goal alone."""
    _check_plant(plant)
    start = time.perf_counter()
    rig, scenarios, T = _setup(plant, quick, seed, T, camera)
    robot = "panda" if plant == "panda" else "arm"
    schedules = {goal: make_schedule(goal, robot, duration) for goal in goals}
    w = rule_window(rule) if window is None or rule == "per-tick" else int(window)
    options = dict(seed=seed, window=w, rate=rate, variant=variant, confirm=confirm)
    runs = {kind: _all_runs(kind, scenarios, rig, T, schedules, options) for kind in CONTROLLERS}
    seconds = time.perf_counter() - start
    setting = dict(plant=plant, seed=seed, quick=quick, variant=variant, T=T, rule=rule, camera=camera)
    setting.update(confirm=confirm, rate=rate, seconds=seconds)
    return {
        goal: _result(scenarios, {kind: runs[kind][goal] for kind in CONTROLLERS}, goal, schedule, setting)
        for goal, schedule in schedules.items()
    }


def _result(scenarios: list[Scenario], results: dict, goal: str, schedule: Any, setting: dict) -> dict:
    """One goal schedule's result (the JSON of ``fgai faults --json``) from its runs."""
    start = time.perf_counter()
    main = results["u-AIC"]["exclude"]
    onset = np.array([s.onset for s in scenarios])
    truth = _truth(scenarios, main.candidates)
    rule = setting["rule"]
    out = {
        "plant": setting["plant"],
        "seed": setting["seed"],
        "quick": setting["quick"],
        "uaic_variant": setting["variant"],
        "T": setting["T"],
        "goal": goal,
        "goal_duration_s": getattr(schedule, "duration", None),
        "rule": rule,
        "camera": setting["camera"],
        "confirm_s": setting["confirm"],
        "rows": {
            kind: _row(runs, truth, onset, {"goal": goal, "rule": rule}) for kind, runs in results.items()
        },
        "threshold": main.threshold.as_dict(),
        "parity": main.parity,
        "scenarios": _scenario_rows(scenarios, results, truth, onset),
        "_runs": results,
        "_onset": onset,
    }
    out["curve"] = {kind: delay_curve(out, kind) for kind in CONTROLLERS}
    out["rules"], out["window_sweep"] = _rule_variants(results, main.threshold, setting["rate"], onset)
    out["claims"] = [c.as_dict() for c in claims(out)]
    out["seconds"] = setting["seconds"] + time.perf_counter() - start
    return out


def _rule_variants(results: dict, threshold: Any, rate: float, onset: np.ndarray) -> tuple[dict, dict]:
    """Both rules and the window sweep, re-thresholded from each no-recovery run (rules.py)."""
    dims, dt = np.asarray(threshold.dims), threshold.dt
    rules, sweep = {}, {}
    for kind, runs in results.items():
        stats = runs["none"].traces["stats"]
        rules[kind] = {name: rethreshold(stats, dims, w, rate, dt, onset) for name, w in RULES.items()}
        sweep[kind] = window_sweep(stats, dims, rate, dt, onset)
    return rules, sweep


def _all_runs(
    kind: str, scenarios: list[Scenario], plant: Any, T: float, schedules: dict, options: dict
) -> dict[str, dict]:
    """Per goal schedule: recovery by exclusion, none and precision learning (the first two
    recorded, for the figures), all ticked as one batch (each run's numbers as alone)."""
    keys = [(goal, rec) for goal in schedules for rec in RUNS]
    parts = [Part(scenarios, rec, schedules[goal], rec != "precision-learning") for goal, rec in keys]
    out: dict[str, dict] = {goal: {} for goal in schedules}
    for (goal, rec), result in zip(keys, run_batches(kind, parts, plant, T, **options)):
        out[goal][rec] = result
    return out


def _isolation_cause(result: dict) -> str:
    """Which faults the u-AIC's run missed, and how: undetected (no fresh exceedance of its
    residuals after the onset) or wrongly isolated, by name."""
    missed = [
        s for s in result["scenarios"] if s["fault"] is not None and not s["u-AIC"]["isolated_correctly"]
    ]
    if not missed:
        return ""
    parts = []
    for s in missed:
        row = s["u-AIC"]
        how = "no alarm after the onset" if row["detected_at_s"] is None else f"blamed {row['isolated_as']}"
        parts.append(f"{s['name']} ({how})")
    return "not isolated: " + "; ".join(parts)


def _recovery_cause(result: dict) -> str:
    """The runs that weigh most in the mean RMSE after the fault, with exclusion."""
    faulty = [s for s in result["scenarios"] if s["fault"] is not None and s["u-AIC"]["rmse_after_fault"]]
    top = sorted(faulty, key=lambda s: -s["u-AIC"]["rmse_after_fault"])[:2]
    worst = "; ".join(
        f"{s['name']}: {s['u-AIC']['rmse_after_fault']:.3g} rad (excluded {s['u-AIC']['excluded']} at "
        f"{s['u-AIC']['isolated_at_s']} s)"
        for s in top
    )
    return (
        f"the mean is dominated by {worst}: the faulty sensor acts until its isolation has held for "
        f"the confirmation time ({result['confirm_s']} s)"
    )


def claims(result: dict) -> list[Claim]:
    """The issue's claims, measured on this result's goal schedule and residual rule."""
    a, u = result["rows"]["AIC"], result["rows"]["u-AIC"]
    ratio = u["rmse_after_fault_no_recovery"] / max(u["rmse_after_fault"], 1e-300)
    where = f"{result['goal']} goals, {result['rule']} rule"
    alarms = f"the u-AIC's alarms come at t = {u['false_alarm_times_s'][:5]} s" + (
        " (the goal step is at t = 0: its prediction has no acceleration)" if result["goal"] == "step" else ""
    )
    return [
        judge(
            f"same threshold rule ({where}): u-AIC 0 false alarms on the healthy runs, the AIC >= 1",
            u["false_alarms"] == 0 and a["false_alarms"] >= 1,
            f"u-AIC {u['false_alarms']}, AIC {a['false_alarms']} (alarm on "
            f"{100 * a['alarm_time_fraction']:.3g} % of healthy time for the AIC, "
            f"{100 * u['alarm_time_fraction']:.3g} % for the u-AIC)",
            "u-AIC 0, AIC >= 1",
            cause=alarms if u["false_alarms"] else "",
            values={"uaic": u["false_alarms"], "aic": a["false_alarms"]},
        ),
        judge(
            f"the u-AIC detects and isolates every injected fault ({where})",
            u["detected"] == u["injected"] and u["isolated"] == u["injected"],
            f"detected {u['detected']}/{u['injected']}, isolated {u['isolated']}/{u['injected']} "
            f"(by {', '.join(f'{k} {v}' for k, v in u['isolated_by'].items())}), "
            f"wrong exclusions {u['wrong_exclusions']}",
            "all of them",
            cause=_isolation_cause(result),
        ),
        judge(
            f"recovery lowers the u-AIC's post-fault RMSE >= 5x ({where})",
            bool(ratio >= 5.0),
            f"{ratio:.3g}x ({u['rmse_after_fault_no_recovery']:.3g} -> {u['rmse_after_fault']:.3g} rad)",
            ">= 5x",
            cause="" if ratio >= 5.0 else _recovery_cause(result),
            values=dict(ratio=ratio),
        ),
    ]


def format_claims(result: dict) -> str:
    return "\n".join(f"  {c.text()}" for c in claims(result))


#: The columns of the results table, in the order the JSON rows hold them.
ROW_KEYS = (
    "false_alarms",
    "injected",
    "detected",
    "isolated",
    "wrong_exclusions",
    "alarm_time_fraction",
    "detection_delay_s",
    "rmse_after_fault",
    "rmse_after_fault_no_recovery",
    "rmse_after_fault_precision_learning",
)


def rows_table(result: dict) -> Table:
    """The results as a :class:`~factorgraph_ai.sims.table.Table`, one row per controller."""
    columns = [Column("controller")] + [Column(k) for k in ROW_KEYS]
    rows = [
        dict({"controller": kind}, **{k: result["rows"][kind][k] for k in ROW_KEYS}) for kind in CONTROLLERS
    ]
    title = (
        f"fault experiment on the {result['plant']} plant, seed {result['seed']}, "
        f"{result['goal']} goals, {result['rule']} rule"
    )
    return Table(columns, rows, title)


def format_rows(result: dict) -> str:
    """The results table (text), one row per controller."""
    return rows_table(result).text()


def public(result: dict) -> dict:
    """The result without its in-memory runs: what --json writes."""
    return {k: v for k, v in result.items() if not k.startswith("_")}


def run_scenario(
    faults: list[Fault],
    goal: tuple[float, float] = (0.5, 0.3),
    plant: str = "analytic",
    T: float = 6.0,
    seed: int = 0,
    schedule: str = "reference",
    rule: str = "per-tick",
    record: bool = False,
) -> dict:
    """One scenario with the given faults, both controllers, recovery by exclusion; ``record``:
    keep each controller's run (its traces) under ``"_runs"`` (for ``fgai faults --video``)."""
    scenario = Scenario(
        tuple(float(g) for g in goal), faults=tuple(faults), name="; ".join(f.label for f in faults)
    )
    goals = make_schedule(schedule, "arm")
    rows, runs = {}, {}
    for kind in CONTROLLERS:
        r = run_batch(
            kind, [scenario], plant, T, seed=seed, schedule=goals, window=rule_window(rule), record=record
        )
        runs[kind] = {"exclude": r}
        blamed = int(r.blamed[0])
        rows[kind] = {
            "alarms": int(r.alarms[0]),
            "detected_at_s": _finite(r.detected_at[0]),
            "isolated_as": label(r.candidates[blamed]) if blamed >= 0 else None,
            "isolated_by": ISOLATION_RULES[r.supervisor.blamed_rule[0]] if blamed >= 0 else None,
            "excluded": label(r.candidates[int(r.excluded[0])]) if r.excluded[0] >= 0 else None,
            "lost_observability": bool(r.unobservable[0]),
            "rmse_after_fault": _finite(r.rmse_after_onset[0]),
        }
    return {
        "plant": plant,
        "seed": seed,
        "goal": schedule,
        "rule": rule,
        "scenario": scenario.name,
        "rows": rows,
        **({"_runs": runs} if record else {}),
    }
