"""Real-time factor of the MuJoCo Panda at 1 kHz with a controller in the loop.

Runs the tracking experiment (joint 1 follows 0.3 cos t around the paper's base pose, sensor
noise on) through :func:`factorgraph_ai.sims.panda.run` twice: with the chosen controller and
with a zero-command controller, so the controller's share of each 1 ms tick is visible.
The real-time factor is simulated seconds / wall-clock seconds (best of ``--repeat`` runs);
the target for simulation + u-AIC is 50x. ``--no-monitor`` leaves out the per-tick read-out
of the controller's free energy and SPE (computed on demand by the active-inference
controllers).

Controllers come from the registry (:func:`factorgraph_ai.models.make_controller`) with
their Panda tunings, e.g. ``--controller uaic`` is ``UAIC(preset="paper-panda")``.
"""

from __future__ import annotations

import argparse
import time

from factorgraph_ai.models import controller_names
from factorgraph_ai.sims import panda

from ._timing import write_json

HELP = "real-time factor of the 1 kHz MuJoCo Panda with a controller, beside a zero-command run"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--controller",
        choices=controller_names("panda"),
        default="pid",
        help="controller in the loop (default: pid, the u-AIC's control law on raw sensors)",
    )
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run (default 10)")
    parser.add_argument(
        "--repeat", type=int, default=3, help="runs per measurement; the best counts (default 3)"
    )
    parser.add_argument(
        "--no-monitor",
        action="store_true",
        help="do not read free_energy/spe each tick (the active-inference controllers compute "
        "them on demand)",
    )


def realtime_factor(controller_name: str, seconds: float, repeat: int, monitor: bool = True) -> float:
    exp = panda.tracking_experiment((1,), T=seconds)
    sim = panda.PandaSim(panda.load_panda("builtin"))  # built once: the timing is the loop, not the compile
    best = float("inf")
    for r in range(max(1, repeat)):
        controller = panda.panda_controller(controller_name)
        start = time.perf_counter()
        panda.run(controller, exp, seed=r, sim=sim, monitor=monitor)
        best = min(best, time.perf_counter() - start)
    return seconds / best


def run(args: argparse.Namespace) -> int:
    seconds, repeat = float(args.seconds), int(args.repeat)
    monitor = not getattr(args, "no_monitor", False)
    rtf = realtime_factor(args.controller, seconds, repeat, monitor)
    rtf_zero = realtime_factor("zero", seconds, repeat, monitor)
    tick_us, zero_us = 1e3 / rtf, 1e3 / rtf_zero  # wall microseconds per simulated 1 ms tick
    print(
        f"MuJoCo Panda, 1 kHz control, {seconds:g} s simulated, best of {repeat}, "
        f"free energy and SPE {'read' if monitor else 'not read'} each tick"
    )
    print(f"{'':>24}{'real-time factor':>18}{'us per tick':>14}")
    print(f"{'sim + ' + args.controller:>24}{rtf:>17.1f}x{tick_us:>14.1f}")
    print(f"{'sim + zero command':>24}{rtf_zero:>17.1f}x{zero_us:>14.1f}")
    print(
        f"controller share of a tick: {max(tick_us - zero_us, 0.0):.1f} us "
        f"({100 * max(tick_us - zero_us, 0.0) / tick_us:.0f} %); "
        f"slowdown vs zero command {rtf_zero / rtf:.2f}x"
    )
    if args.controller in ("uaic", "aic"):
        print(f"target 50x real time: {'met' if rtf >= 50 else 'not met'}")
    write_json(
        getattr(args, "json", None),
        {
            "controller": args.controller,
            "seconds": seconds,
            "repeat": repeat,
            "monitor": monitor,
            "realtime_factor": rtf,
            "realtime_factor_zero_command": rtf_zero,
            "us_per_tick": tick_us,
            "us_per_tick_zero_command": zero_us,
        },
    )
    return 0
