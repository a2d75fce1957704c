"""``fgai sweep SPEC.toml`` and ``fgai tune SPEC.toml``: the command line of the sweeps."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from factorgraph_ai.checks import count_flag

from .engine import EngineOptions
from .spec import load_sweep_spec
from .sweep import plan_chunks, run_sweep
from .tune import run_tune
from .tune_spec import load_tune_spec

__all__ = ["register_sweeps_cli"]


def _engine(args: argparse.Namespace) -> EngineOptions:
    return EngineOptions(
        scheduler=args.scheduler, workers=args.workers, retries=args.retries, dashboard=args.dashboard
    )


def _sweep(args: argparse.Namespace) -> int:
    spec = load_sweep_spec(args.spec)
    chunks = plan_chunks(spec)
    done: list[str] = []

    def progress(chunk, arrays) -> None:
        done.append(chunk.name)
        print(f"chunk {chunk.name} done ({len(done)} this run, {len(chunks)} in all)", flush=True)

    try:
        figures = Path(args.figures) if args.figures else True
        result = run_sweep(
            spec, args.out, _engine(args), args.resume, progress, figures, force=args.force, yes=args.yes
        )
    except KeyboardInterrupt:
        print(
            f"fgai sweep: interrupted; {len(done)} chunk(s) of this run are kept in "
            f"{Path(args.out) / 'chunks'}; "
            f"continue with: fgai sweep {args.spec} --out {args.out} --resume",
            file=sys.stderr,
        )
        return 130
    print(Path(result.files["summary_md"]).read_text(), end="")
    for role, path in result.files.items():
        print(f"wrote {path} ({role})")
    return 0


def _tune(args: argparse.Namespace) -> int:
    spec = load_tune_spec(args.spec)
    result = run_tune(spec, args.out, _engine(args), force=args.force, yes=args.yes)
    paper = "outside the space" if result.paper_value is None else f"{result.paper_value:.6g}"
    print(f"best objective {result.best_value:.6g} (the registry preset: {paper})")
    print(f"best options: {result.best_options}")
    for role, path in result.files.items():
        print(f"wrote {path} ({role})")
    return 0


def _engine_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scheduler",
        help="a Dask scheduler address (tcp://host:8786) for an existing cluster, or 'inline' to run "
        "in this process without Dask (default: an embedded LocalCluster, one worker per core)",
    )
    p.add_argument(
        "--workers",
        type=count_flag("--workers", 1, 1024),
        help="workers of the embedded LocalCluster (default: the cores)",
    )
    p.add_argument(
        "--retries",
        type=count_flag("--retries", 0, 100),
        default=2,
        help="times a failed chunk is resubmitted (default 2)",
    )
    p.add_argument(
        "--dashboard",
        action="store_true",
        help="serve the embedded cluster's Dask dashboard on a random local port (default: no HTTP at all)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write into a folder that holds other files (they are kept, renamed aside if in the way), "
        "or start an earlier run's folder over",
    )
    p.add_argument("--yes", action="store_true", help="run even when the size estimate is over the budget")


def register_sweeps_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``fgai sweep`` and ``fgai tune`` to the ``fgai`` parser's subcommands."""
    s = sub.add_parser("sweep", help="Monte-Carlo robustness of registry controllers (TOML spec, on Dask)")
    s.add_argument("spec", help="the sweep spec, a TOML file (see docs/sweeps.md)")
    s.add_argument("--out", default="results/sweep", help="results folder (default results/sweep)")
    s.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    s.add_argument("--figures", help="folder for the two figures (default: --out)")
    _engine_flags(s)
    s.set_defaults(func=_sweep)
    t = sub.add_parser("tune", help="tune a registry controller with Optuna (TOML spec, on Dask)")
    t.add_argument("spec", help="the tuning spec, a TOML file (see docs/sweeps.md)")
    t.add_argument("--out", default="results/tune", help="results folder (default results/tune)")
    _engine_flags(t)
    t.set_defaults(func=_tune)
