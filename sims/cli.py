"""Commands of the simulations: ``fgai table1``, ``fgai figure collision``, ``fgai reproduce``."""

from __future__ import annotations

import argparse
from pathlib import Path

from factorgraph_ai.files import write_json
from factorgraph_ai.folders import results_folder
from factorgraph_ai.models import DEFAULT_PREDICTION, PREDICTIONS
from factorgraph_ai.provenance import stamp

from .arm2dof.figure import GOAL, PAPER_BELIEF_AT_4S, belief_at, draw_collision_figure, run_figure_case
from .arm2dof.table1 import format_claims, format_table, run_table1, write_csv
from .arm2dof.table1_figure import draw_table1
from .arm2dof.video import write_arm_video
from .cli_help import fill_help
from .experiment_flags import add_experiment_flags, check_experiment_outputs, command_settings, save_result
from .faults.cli import register_faults_cli
from .outputs import add_force_flag, check_run_outputs, save_runs
from .panda.cli import register_panda_cli
from .reproduce import reproduce
from .run_scope import run_scope
from .sweeps.cli import register_sweeps_cli


def _workers(text: str) -> int:
    """--workers: a whole number >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--workers takes a whole number, not {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(
            f"--workers must be at least 1 (1: one part after the other), not {n}"
        )
    return n


def _trials(text: str) -> int:
    """--trials: 1 to 100, the number of shared draws per row."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--trials takes a whole number, not {text!r}") from None
    if not 1 <= n <= 100:
        raise argparse.ArgumentTypeError(
            f"--trials must be between 1 and 100 (the shared draws hold 100), not {n}"
        )
    return n


def _table1(args: argparse.Namespace) -> int:
    check_experiment_outputs(args)
    options = command_settings(args, ("aic", "uaic"), "arm2dof")  # --set wins over --config
    with run_scope(keep_trials=bool(args.save)) as scope:  # --save: every trial's metrics
        result = run_table1(
            args.trials,
            args.variant,
            args.plant,
            args.seed,
            progress=not args.no_progress,
            carry_integral=not args.reset_integral,
            settling_band=args.settling_band,
            prediction=args.prediction,
            options=options,
        )
    print(format_table(result))
    print("the paper's claims:")
    print(format_claims(result))
    if args.json:
        write_json(args.json, stamp(result, seed=args.seed))
        print(f"wrote {args.json}")
    if args.out:
        _table1_folder(result, args)
    if args.plot:
        print(f"wrote {draw_table1(result, args.plot)}")
    if args.save:
        print(f"wrote {save_result(args.save, result, scope.trials)}")
    return 0


def _table1_folder(result: dict, args: argparse.Namespace) -> None:
    """--out DIR: table1.json and table1.csv, through the folder guard (staged, then swapped in)."""
    out = Path(args.out)
    with results_folder(out, "table1", {"seed": args.seed}, staged=True, force=args.force) as guard:
        write_json(guard.path / "table1.json", stamp(result, seed=args.seed))
        write_csv(result, guard.path / "table1.csv")
    _report_kept(guard)
    print(f"wrote {out / 'table1.json'} and {out / 'table1.csv'}")


def _report_kept(guard) -> None:
    for path in guard.kept:
        print(f"kept a file that was in the way as {path}")


def _figure(args: argparse.Namespace) -> int:
    check_experiment_outputs(args)
    options = command_settings(args, ("aic", "uaic"), "arm2dof")
    runs = run_figure_case(args.variant, args.plant, args.seed, options)
    path = draw_collision_figure(runs, Path(args.plot) if args.plot else Path(args.out) / "collision.png")
    if args.save:
        print(f"wrote {save_runs(args.save, runs)}")
    if args.video:
        print(f"wrote {write_arm_video(runs['u-AIC'].t, runs['u-AIC'].q, GOAL, args.video)}")
    beliefs = {title: belief_at(run, 4.0) for title, run in runs.items()}
    print(f"AIC belief mu_1 at t = 4 s: {beliefs['AIC']:.4f} rad (paper: {PAPER_BELIEF_AT_4S})")
    true_q = float(runs["u-AIC"].q[4000, 0])
    print(f"u-AIC belief mu_1 at t = 4 s: {beliefs['u-AIC']:.4f} rad, true q_1: {true_q:.4f} rad")
    print(f"wrote {path}")
    if args.json:
        payload = {
            "belief_mu1_at_4s": beliefs,
            "true_q1_at_4s": true_q,
            "paper_aic_belief_at_4s": PAPER_BELIEF_AT_4S,
        }
        write_json(args.json, stamp({**payload, "options": options}, seed=args.seed))
        print(f"wrote {args.json}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    check_run_outputs(args)
    reproduce(
        Path(args.out),
        quick=args.quick,
        progress=not args.no_progress,
        force=args.force,
        workers=args.workers,
    )
    return 0


def _add_table1_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("table1", help="reproduce the paper's Table I on the 2-DOF arm")
    p.add_argument("--trials", type=_trials, default=100, help="trials per row, 1-100 (default 100)")
    p.add_argument(
        "--variant",
        choices=["paper", "matlab"],
        default="matlab",
        help="u-AIC variant (default: matlab, the authors' script that produced Table I)",
    )
    p.add_argument(
        "--prediction",
        choices=list(PREDICTIONS),
        help="paper variant: how its prediction step is read, 'belief' (descend from the belief) or "
        f"'predict-correct' (descend from x_hat); default {DEFAULT_PREDICTION}",
    )
    p.add_argument("--plant", choices=["analytic", "mujoco"], default="analytic")
    helps = {
        "json": "write the table as JSON here",
        "plot": "draw the four metrics of each row beside the paper's (bars) to this .png, .svg or .pdf file",
        "config": "a preset file (fgai tune's best.json) tuning the AIC or the u-AIC row",
        "save": "write every trial's metrics and draws (goal, collision start and duration) under "
        "<controller>/<band>/... (2n trials: the n without collision first) and the table's numbers "
        "under result/... to this .npz file",
    }
    add_experiment_flags(p, helps, omit=("--video",))  # why not: tests/layout/test_cli_surface.py
    p.add_argument("--out", help="also write table1.json and table1.csv into this folder")
    add_force_flag(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--reset-integral",
        action="store_true",
        help="start every u-AIC trial with a zero integral (the authors' script carries it over)",
    )
    p.add_argument(
        "--settling-band",
        choices=["step", "peak"],
        default="step",
        help="settling band: 0.5 %% of the step size (default, the reference settings) or of the peak "
        "error (older MATLAB stepinfo)",
    )
    p.set_defaults(func=_table1)


def _add_figure_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figure", help="the paper's simulation figures")
    fsub = p.add_subparsers(dest="figure", required=True)
    c = fsub.add_parser("collision", help="AIC and u-AIC on the 2-DOF arm blocked for 3 s")
    c.add_argument("--out", default="results")
    c.add_argument("--variant", choices=["paper", "matlab"], default="matlab")
    c.add_argument("--plant", choices=["analytic", "mujoco"], default="analytic")
    helps = {
        "plot": "draw the figure to this .png, .svg or .pdf file (default: collision.png in --out)",
        "video": "render the u-AIC's run at real time (two links, the goal as a ghost) to this .gif or .mp4",
        "json": "write the beliefs at t = 4 s (the paper's numbers) as JSON here",
    }
    add_experiment_flags(c, helps)
    c.set_defaults(func=_figure)


def _add_reproduce_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="run every result of the paper and write results/report.md")
    p.add_argument("--out", default="results")
    p.add_argument("--quick", action="store_true", help="10 trials per Table I row (for CI)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_force_flag(p)
    p.add_argument(
        "--workers",
        type=_workers,
        default=None,
        help="processes that run the report's parts side by side (default: one per core, at most 2; "
        "1: one after the other in this process)",
    )
    p.set_defaults(func=_reproduce)


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``fgai table1``, ``fgai figure collision``, ``fgai reproduce``, the Panda's commands
    and ``fgai sweep`` / ``fgai tune`` to the ``fgai`` parser's subcommands."""
    _add_table1_command(sub)
    _add_figure_command(sub)
    _add_reproduce_command(sub)
    register_panda_cli(sub)
    register_sweeps_cli(sub)
    register_faults_cli(sub)
    fill_help(sub)  # one help text per shared flag (--seed, --out, --plant, ...)
