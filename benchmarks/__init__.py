"""Benchmarks: each times our code beside a baseline measured in the same run and prints
the ratio. They are run by hand or with ``fgai bench NAME``; tests never time anything."""

from __future__ import annotations

import argparse
import functools
from collections.abc import Callable
from pathlib import Path

from factorgraph_ai import ModelError

from . import (
    bench_core,
    bench_graph,
    bench_nonlinear,
    bench_online,
    bench_panda,
    bench_scale,
    bench_sweep,
    bench_table1,
)

__all__ = ["BENCHMARKS", "register_cli"]

#: name -> module; each module has HELP, add_arguments(parser) and run(args)
BENCHMARKS = {
    "core": bench_core,
    "table1": bench_table1,
    "panda": bench_panda,
    "scale": bench_scale,
    "nonlinear": bench_nonlinear,
    "sweep": bench_sweep,
    "graph": bench_graph,
    "online": bench_online,
}


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``fgai bench NAME`` for every benchmark to the ``fgai`` parser's subcommands."""
    p = sub.add_parser("bench", help="benchmarks that print ratios against a baseline run alongside")
    bsub = p.add_subparsers(dest="bench", required=True)
    for name, mod in BENCHMARKS.items():
        bp = bsub.add_parser(name, help=mod.HELP)
        bp.add_argument("--json", help="write the measured timings and ratios to this JSON file")
        mod.add_arguments(bp)
        bp.set_defaults(func=functools.partial(_checked_run, mod.run))


def _checked_run(run: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """The benchmark, after its --json target is checked: a folder, or a file in a missing folder,
    would otherwise be found only when the run (minutes of it) is done."""
    path = getattr(args, "json", None)
    if path:
        target = Path(path)
        if target.is_dir():
            raise ModelError(f"--json {path}: is a folder; give a file name, e.g. {target / 'bench.json'}")
        if not target.parent.is_dir():
            raise ModelError(f"--json {path}: the folder {target.parent} does not exist; create it first")
    if getattr(args, "repeat", 1) < 1:  # the rounds of bench graph
        raise ModelError(f"--repeat {args.repeat}: give at least 1 round")
    return run(args)
