"""The tick of a GraphController beside the built-in u-AIC's, on the Panda's size (7 joints).

Rows, each one controller's ``step`` alone (fixed readings, no simulator), best of ``--repeat``
rounds, the rounds of the rows alternating so that a change of the machine's load reaches every
row alike:

- ``uaic``: ``UAIC(preset="paper-panda")``, the baseline;
- ``uaic as graph``: the same model re-declared through ``GraphController`` (``uaic_as_graph``):
  the goal is a ratio within 1.5x of the baseline;
- ``horizon H=...``: the horizon u-AIC (``uaic_horizon``) with the Panda's dynamics.
"""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from factorgraph_ai.checks import count_flag
from factorgraph_ai.models import UAIC, uaic_as_graph, uaic_horizon

from ._timing import best_per_call_us, write_json

HELP = "a GraphController's tick (the re-declared u-AIC, the horizon u-AIC) beside the u-AIC's"
GOAL = 1.5


#: the longest horizon timed: the horizon graph grows with H, and a typo of a few zeros would
#: build one no machine holds
MAX_HORIZON = 1000


def horizons_flag(text: str) -> list[int]:
    """--horizons: whole numbers 1..MAX_HORIZON separated by commas, refused at parse naming the flag."""
    parts = [part for part in text.split(",") if part.strip()]
    if not parts:
        raise argparse.ArgumentTypeError("--horizons takes whole numbers separated by commas, e.g. 1,5,20")
    check = count_flag("--horizons", 1, MAX_HORIZON)
    return [check(part) for part in parts]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--horizons",
        type=horizons_flag,
        default="1,5,20,50",
        help=f"horizons to time, 1 to {MAX_HORIZON} each, separated by commas (default 1,5,20,50)",
    )
    parser.add_argument("--repeat", type=int, default=5, help="rounds; the best counts (default 5)")


def _makers(horizons: list[int]) -> dict[str, Callable[[], Any]]:
    from factorgraph_ai.sims.panda.controllers import panda_dynamics

    dyn = panda_dynamics()
    makers: dict[str, Callable[[], Any]] = {
        "uaic": lambda: UAIC(preset="paper-panda"),
        "uaic as graph": lambda: uaic_as_graph("paper-panda"),
    }
    for H in horizons:
        makers[f"horizon H={H}"] = functools.partial(uaic_horizon, H, dynamics=dyn)
    return makers


def tick_times(horizons: list[int], repeat: int) -> tuple[dict, dict]:
    """(name -> best microseconds per step, name -> seconds to build)."""
    rng = np.random.default_rng(0)
    y, dy, goal, gv = (rng.normal(scale=0.01, size=7) for _ in range(4))
    controllers, build = {}, {}
    for name, make in _makers(horizons).items():
        start = time.perf_counter()
        controllers[name] = make().reset(np.zeros(7))
        build[name] = time.perf_counter() - start
        controllers[name].step(y, dy, goal, gv)  # compiles the kernel outside the timing
    best = dict.fromkeys(controllers, float("inf"))
    for _ in range(max(1, repeat)):
        for name, ctrl in controllers.items():
            step = functools.partial(ctrl.step, y, dy, goal, gv)
            best[name] = min(best[name], best_per_call_us(step, repeat=1))
    return best, build


def run(args: argparse.Namespace) -> int:
    best, build = tick_times(list(args.horizons), int(args.repeat))
    base = best["uaic"]
    print("controller step alone, 7 joints, best of", args.repeat, "rounds")
    print(f"{'':>16}{'us per tick':>13}{'x u-AIC':>9}{'build s':>9}")
    for name, us in best.items():
        print(f"{name:>16}{us:>13.2f}{us / base:>9.2f}{build[name]:>9.2f}")
    ratio = best["uaic as graph"] / base
    print(
        f"uaic as graph: {ratio:.2f}x the u-AIC's tick ({'within' if ratio <= GOAL else 'OUTSIDE'} {GOAL}x)"
    )
    write_json(getattr(args, "json", None), {"us_per_tick": best, "build_s": build, "ratio_graph": ratio})
    return 0
