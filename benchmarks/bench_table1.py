"""The whole Table I (400 trials of 20 s at 1 kHz) batched, against a straightforward
loop that runs one trial at a time, measured in the same run.

The sequential figure is measured on a subset of trials and scaled to 400 (it says so):
one trial at a time costs about as much per tick as a batch of 200, so all 400 would
take minutes.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from factorgraph_ai.sims.arm2dof import load_trials, run_table1, simulate
from factorgraph_ai.sims.arm2dof.table1 import DT, T_RUN, table1_controller
from factorgraph_ai.sims.metrics import MetricAccumulator

from ._timing import write_json

HELP = "time Table I batched against one trial at a time"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--sequential-trials",
        type=int,
        default=4,
        help="trials (per controller) timed one at a time, then scaled to 400 (default 4)",
    )


def sequential_seconds(n_trials: int) -> float:
    """Run n_trials trials of each controller one at a time; seconds per trial pair."""
    trials = load_trials(collision=True)
    start = time.perf_counter()
    for kind in ("AIC", "u-AIC"):
        for i in range(n_trials):
            goal = trials["goal"][i]
            collision = (trials["collision_start"][i], trials["collision_duration"][i])
            acc = MetricAccumulator(goal[None, :], np.array([collision[0]]), T=T_RUN)
            simulate(
                table1_controller(kind, "matlab"),
                goal=goal,
                T=T_RUN,
                dt=DT,
                collision=collision,
                record=False,
                accumulators=acc,
                trial_ids=[i],
            )
    return time.perf_counter() - start


def run(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    run_table1(100)
    batched = time.perf_counter() - start
    n = max(1, args.sequential_trials)
    measured = sequential_seconds(n)
    sequential = measured * (200 / n)  # 2 controllers x 200 trials = 400 trials
    print("Table I, 400 trials x 20 s at 1 kHz (analytic plant)")
    print(
        "  batched (200-trial batches; the u-AIC takes a second pass for the carried integral): "
        f"{batched:.1f} s"
    )
    print(
        f"  one trial at a time:                 {sequential:8.1f} s "
        f"(measured on {2 * n} trials: {measured:.1f} s, scaled to 400)"
    )
    print(f"  ratio sequential / batched:          {sequential / batched:8.1f}")
    write_json(
        args.json,
        {
            "batched_s": batched,
            "sequential_s": sequential,
            "ratio": sequential / batched,
            "sequential_measured_trials": 2 * n,
            "sequential_scaled": True,
        },
    )
    return 0
