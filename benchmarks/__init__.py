"""Benchmarks: each times our code beside a baseline measured in the same run and prints
the ratio. They are run by hand or with ``fgai bench NAME``; tests never time anything."""

from __future__ import annotations

import argparse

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
        bp.set_defaults(func=mod.run)
