"""Real-time factor of the MuJoCo Panda at 1 kHz with each controller in the loop.

Runs the tracking experiment (joint 1 follows 0.3 cos t around the paper's base pose, sensor
noise on) through :func:`factorgraph_ai.sims.panda.run` with the paper's controllers (u-AIC,
AIC), reading their free energy and SPE every tick, and beside them ``pid``, ``impedance``
and the zero command, whose loop is the simulation alone: a controller's share of a tick is
its time per tick less the zero command's. The real-time factor is simulated seconds /
wall-clock seconds, the best of ``--repeat`` runs; the runs of the rows alternate, so that
a change of the machine's load reaches every row alike. The goal for the u-AIC and the AIC
with their read-outs is 100x (never below 70x). ``--no-monitor`` leaves the read-outs out.

Controllers come from the registry (:func:`factorgraph_ai.models.make_controller`) with
their Panda tunings, e.g. ``uaic`` is ``UAIC(preset="paper-panda")``.
"""

from __future__ import annotations

import argparse
import time

from factorgraph_ai.models import controller_names
from factorgraph_ai.sims import panda

from ._timing import write_json

HELP = (
    "real-time factor of the 1 kHz MuJoCo Panda with the paper's controllers, the horizon u-AIC, "
    "pid, impedance, zero"
)

#: the rows, the paper's controllers first, then the horizon u-AIC (H = 20, issue 22); ``zero`` is
#: the yardstick
ROWS = ("uaic", "aic", "uaic-horizon", "pid", "impedance", "zero")
GOAL, FLOOR = 100.0, 70.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--controller",
        choices=controller_names("panda"),
        default=None,
        help="also measure this controller (the rows are always uaic, aic, uaic-horizon, pid, "
        "impedance, zero)",
    )
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run (default 10)")
    parser.add_argument(
        "--repeat", type=int, default=3, help="runs per measurement; the best counts (default 3)"
    )
    parser.add_argument(
        "--no-monitor",
        action="store_true",
        help="do not read free_energy/spe each tick",
    )


def _one_run(sim: panda.PandaSim, exp: panda.Experiment, name: str, seed: int, monitor: bool) -> float:
    controller = panda.panda_controller(name)  # built outside the timing: the loop is timed, not the compile
    start = time.perf_counter()
    panda.run(controller, exp, seed=seed, sim=sim, monitor=monitor)
    return time.perf_counter() - start


def realtime_factors(names: tuple[str, ...], seconds: float, repeat: int, monitor: bool = True) -> dict:
    """name -> simulated seconds per wall second, best of ``repeat`` runs taken in turn."""
    exp = panda.tracking_experiment((1,), T=seconds)
    sim = panda.PandaSim(panda.load_panda("builtin"))
    best = {name: float("inf") for name in names}
    for r in range(max(1, repeat)):
        for name in names:
            best[name] = min(best[name], _one_run(sim, exp, name, r, monitor))
    return {name: seconds / wall for name, wall in best.items()}


def realtime_factor(controller_name: str, seconds: float, repeat: int, monitor: bool = True) -> float:
    """One controller's real-time factor (see :func:`realtime_factors`)."""
    return realtime_factors((controller_name,), seconds, repeat, monitor)[controller_name]


def rows_of(factors: dict) -> dict:
    """Per row: the real-time factor, microseconds per 1 ms tick, and the controller's share of
    them (the tick less the zero command's, measured in the same run)."""
    zero_us = 1e3 / factors["zero"]
    rows = {}
    for name, rtf in factors.items():
        us = 1e3 / rtf
        rows[name] = {"realtime_factor": rtf, "us_per_tick": us, "controller_us": max(us - zero_us, 0.0)}
    return rows


def _print_rows(rows: dict, seconds: float, repeat: int, monitor: bool) -> None:
    print(
        f"MuJoCo Panda, 1 kHz control, {seconds:g} s simulated, best of {repeat}, "
        f"free energy and SPE {'read' if monitor else 'not read'} each tick"
    )
    print(f"{'':>20}{'real-time factor':>18}{'us per tick':>14}{'controller us':>15}")
    for name, row in rows.items():
        label = "sim + zero command" if name == "zero" else f"sim + {name}"
        print(
            f"{label:>20}{row['realtime_factor']:>17.1f}x{row['us_per_tick']:>14.1f}{row['controller_us']:>15.1f}"
        )
    for name in ("uaic", "aic"):
        rtf = rows[name]["realtime_factor"]
        verdict = "met" if rtf >= GOAL else ("above the 70x floor" if rtf >= FLOOR else "BELOW the 70x floor")
        print(f"{name}: {GOAL:.0f}x goal {'met' if rtf >= GOAL else 'not met'} ({verdict})")


def run(args: argparse.Namespace) -> int:
    seconds, repeat = float(args.seconds), int(args.repeat)
    monitor = not getattr(args, "no_monitor", False)
    extra = getattr(args, "controller", None)
    names = ROWS if extra in (None, *ROWS) else ROWS[:-1] + (extra, "zero")
    rows = rows_of(realtime_factors(names, seconds, repeat, monitor))
    _print_rows(rows, seconds, repeat, monitor)
    write_json(
        getattr(args, "json", None),
        {
            "seconds": seconds,
            "repeat": repeat,
            "monitor": monitor,
            "rows": rows,
            "realtime_factor": rows["uaic"]["realtime_factor"],
            "realtime_factor_zero_command": rows["zero"]["realtime_factor"],
            "us_per_tick": rows["uaic"]["us_per_tick"],
            "us_per_tick_zero_command": rows["zero"]["us_per_tick"],
        },
    )
    return 0
