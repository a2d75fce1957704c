"""Real-time factor of the MuJoCo Panda at 1 kHz with each controller in the loop.

Runs the tracking experiment (joint 1 follows 0.3 cos t around the paper's base pose, sensor
noise on) through :func:`factorgraph_ai.sims.panda.run` with the paper's controllers (u-AIC,
AIC), reading their free energy and SPE every tick, and beside them ``pid``, ``impedance``
and the zero command, whose loop is the simulation alone: a controller's share of a tick is
its time per tick less the zero command's. The real-time factor is simulated seconds /
wall-clock seconds, the best of ``--repeat`` runs; the runs of the rows alternate, so that
a change of the machine's load reaches every row alike. The goal for the u-AIC and the AIC
with their read-outs is 100x (never below 70x). ``--no-monitor`` leaves the read-outs out.

The limit is MuJoCo alone: ``mj_step(m, d, nstep=N)`` with a zero command from the same
start, timed in turn with the rows; each row's ``fraction_of_limit`` is its real-time factor
over the limit's. The u-AIC and the AIC run inside MuJoCo's control callback (the compiled
loop); the ``python_loop`` rows time them through the Python loop as well (``run(...,
compiled=False)``), the loop they had before, side by side. The 2-DOF MuJoCo arm's rows
(``"arm2dof"`` in the JSON) are the same measurement for one arm trial through ``simulate``.
``--clock cpu`` times every row by the CPU time of the calling thread instead of the wall
clock: on a machine other jobs share, the wall clock mostly measures the share of a core
the process gets. ``--clock process`` counts every thread of the process (MuJoCo's and
BLAS's threads, if any).

Controllers come from the registry (:func:`factorgraph_ai.models.make_controller`) with
their Panda tunings, e.g. ``uaic`` is ``UAIC(preset="paper-panda")``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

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
#: the rows also timed through the Python loop
PYTHON_LOOP = ("uaic", "aic")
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
        "--clock",
        choices=tuple(CLOCKS),
        default="wall",
        help="time by the wall clock (default), the CPU time of this thread (a loaded machine) or "
        "of the whole process (its helper threads counted)",
    )
    parser.add_argument(
        "--no-monitor",
        action="store_true",
        help="do not read free_energy/spe each tick",
    )


#: ``--clock``: wall-clock seconds, or the CPU seconds of the calling thread (on a loaded
#: machine the share of a core a process gets; every run here ticks on the calling thread,
#: its physics inside ``mj_step`` included), or of every thread of the process
CLOCKS: dict[str, Callable[[], float]] = {
    "wall": time.perf_counter,
    "cpu": time.thread_time,
    "process": time.process_time,
}


def _one_run(
    sim: panda.PandaSim,
    exp: panda.Experiment,
    name: str,
    seed: int,
    monitor: bool,
    compiled: bool = True,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    controller = panda.panda_controller(name)  # built outside the timing: the loop is timed, not the compile
    start = clock()
    panda.run(controller, exp, seed=seed, sim=sim, monitor=monitor, compiled=compiled)
    return clock() - start


def _limit_run(
    sim: panda.PandaSim, exp: panda.Experiment, seconds: float, clock: Callable[[], float] = time.perf_counter
) -> float:
    """MuJoCo alone: the experiment's start, a zero command, one ``mj_step(m, d, nstep=N)``."""
    sim.reset(exp.q0)
    sim.data.ctrl[:] = 0.0
    ticks = int(round(seconds / sim.dt))
    start = clock()
    sim.coast(ticks)
    return clock() - start


def realtime_factors(
    names: tuple[str, ...],
    seconds: float,
    repeat: int,
    monitor: bool = True,
    python_loop: tuple[str, ...] = (),
    clock: Callable[[], float] = time.perf_counter,
) -> dict:
    """name -> simulated seconds per second of ``clock`` (wall by default), best of ``repeat``
    runs taken in turn; with ``"limit"`` (MuJoCo alone, see the module docstring) and
    ``"<name> (python loop)"`` for the names in ``python_loop``."""
    exp = panda.tracking_experiment((1,), T=seconds)
    sim = panda.PandaSim(panda.load_panda("builtin"))
    timed = {name: (name, True) for name in names}
    timed.update({f"{name} (python loop)": (name, False) for name in python_loop})
    best = {name: float("inf") for name in ("limit", *timed)}
    for r in range(max(1, repeat)):
        best["limit"] = min(best["limit"], _limit_run(sim, exp, seconds, clock))
        for label, (name, compiled) in timed.items():
            best[label] = min(best[label], _one_run(sim, exp, name, r, monitor, compiled, clock))
    return {name: seconds / wall for name, wall in best.items()}


def realtime_factor(controller_name: str, seconds: float, repeat: int, monitor: bool = True) -> float:
    """One controller's real-time factor (see :func:`realtime_factors`)."""
    return realtime_factors((controller_name,), seconds, repeat, monitor)[controller_name]


def arm_factors(seconds: float, repeat: int, clock: Callable[[], float] = time.perf_counter) -> dict:
    """The 2-DOF MuJoCo arm (one trial, the protocol's goal, sensor noise on): the limit
    (``mj_step(m, d, nstep=N)`` with a zero command from the arm's start) and the u-AIC and the
    AIC through :func:`~factorgraph_ai.sims.arm2dof.simulate`, compiled and (``"<name> (python
    loop)"``) in its Python ticks, taken in turn like the Panda's rows."""
    from factorgraph_ai.models import make_controller
    from factorgraph_ai.sims.arm2dof import simulate
    from factorgraph_ai.sims.arm2dof.mujoco_plant import MujocoArm2Dof

    plant = MujocoArm2Dof(1)
    ticks = int(round(seconds / plant.dt))
    timed = {
        f"{name}{label}": (name, label == "") for name in ("uaic", "aic") for label in ("", " (python loop)")
    }
    best = {name: float("inf") for name in ("limit", *timed)}
    for r in range(max(1, repeat)):
        plant.reset()
        plant.data[0].ctrl[:] = 0.0
        start = clock()
        plant.coast(ticks)
        best["limit"] = min(best["limit"], clock() - start)
        for label, (name, compiled) in timed.items():
            controller = make_controller(name, "arm2dof")
            start = clock()
            simulate(controller, "mujoco", T=seconds, seed=r, compiled=compiled)
            best[label] = min(best[label], clock() - start)
    return {name: seconds / wall for name, wall in best.items()}


def rows_of(factors: dict) -> dict:
    """Per row: the real-time factor, microseconds per 1 ms tick, the controller's share of
    them (the tick less the zero command's, measured in the same run) and, when the limit was
    measured, the fraction of the limit's rate; the limit itself is not a row."""
    zero_us = 1e3 / factors["zero"]
    limit = factors.get("limit")
    rows = {}
    for name, rtf in factors.items():
        if name == "limit":
            continue
        us = 1e3 / rtf
        rows[name] = {"realtime_factor": rtf, "us_per_tick": us, "controller_us": max(us - zero_us, 0.0)}
        if limit is not None:
            rows[name]["fraction_of_limit"] = rtf / limit
    return rows


def _print_rows(rows: dict, limit: float, seconds: float, repeat: int, monitor: bool) -> None:
    print(
        f"MuJoCo Panda, 1 kHz control, {seconds:g} s simulated, best of {repeat}, "
        f"free energy and SPE {'read' if monitor else 'not read'} each tick"
    )
    print(f"{'':>30}{'real-time factor':>18}{'us per tick':>14}{'controller us':>15}{'of limit':>10}")
    print(f"{'limit: mj_step(nstep=N), u = 0':>30}{limit:>17.1f}x{1e3 / limit:>14.1f}{'':>15}{1.0:>10.0%}")
    for name, row in rows.items():
        label = "sim + zero command" if name == "zero" else f"sim + {name}"
        print(
            f"{label:>30}{row['realtime_factor']:>17.1f}x{row['us_per_tick']:>14.1f}"
            f"{row['controller_us']:>15.1f}{row['fraction_of_limit']:>10.0%}"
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
    clock_name = getattr(args, "clock", "wall")
    clock = CLOCKS[clock_name]
    factors = realtime_factors(names, seconds, repeat, monitor, PYTHON_LOOP, clock)
    every = rows_of(factors)
    rows = {name: every[name] for name in names}
    python_loop = {name: every[f"{name} (python loop)"] for name in PYTHON_LOOP}
    if clock_name != "wall":
        whose = "this thread's" if clock_name == "cpu" else "the whole process's"
        print(f"timed by {whose} CPU time (--clock {clock_name}), not the wall clock")
    _print_rows(every, factors["limit"], seconds, repeat, monitor)
    arm = arm_factors(seconds, repeat, clock)
    arm_rows = {
        name: {"realtime_factor": rtf, "fraction_of_limit": rtf / arm["limit"]} for name, rtf in arm.items()
    }
    print(f"2-DOF MuJoCo arm, 1 kHz, {seconds:g} s simulated, best of {repeat} (simulate, one trial)")
    for name, row in arm_rows.items():
        label = "limit: mj_step(nstep=N), u = 0" if name == "limit" else f"arm + {name}"
        print(f"{label:>30}{row['realtime_factor']:>17.1f}x{row['fraction_of_limit']:>10.0%}")
    write_json(
        getattr(args, "json", None),
        {
            "seconds": seconds,
            "clock": clock_name,
            "repeat": repeat,
            "monitor": monitor,
            "limit": {"realtime_factor": factors["limit"], "us_per_tick": 1e3 / factors["limit"]},
            "rows": rows,
            "python_loop": python_loop,
            "realtime_factor": rows["uaic"]["realtime_factor"],
            "realtime_factor_zero_command": rows["zero"]["realtime_factor"],
            "us_per_tick": rows["uaic"]["us_per_tick"],
            "us_per_tick_zero_command": rows["zero"]["us_per_tick"],
            "arm2dof": arm_rows,
        },
    )
    return 0
