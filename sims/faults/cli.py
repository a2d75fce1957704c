"""``fgai faults``: the fault experiment, or one run with the faults given as ``--fault``."""

from __future__ import annotations

import argparse
from pathlib import Path

from factorgraph_ai.checks import number_flag
from factorgraph_ai.files import write_json
from factorgraph_ai.folders import results_folder
from factorgraph_ai.provenance import stamp

from ..outputs import add_force_flag, check_folder, check_output, seed_flag
from .experiment import PLANTS, format_claims, format_rows, public, run_faults, run_scenario
from .figures import draw_delay_curve, draw_residuals
from .spec import Fault, FaultError

#: the longest run a command takes (s): a typo of a few zeros would otherwise run for hours
MAX_T = 3600.0


def parse_fault(text: str) -> Fault:
    """``encoder:1:stuck:4.0`` or ``camera:occlusion:2.5`` (an optional last field: the size)."""
    parts = text.split(":")
    try:
        if parts[0] == "encoder":
            sensor, joint, kind, at, *size = parts
            return Fault(sensor, int(joint), kind, float(at), float(size[0]) if size else None)
        sensor, kind, at, *size = parts
        return Fault(sensor, None, kind, float(at), float(size[0]) if size else None)
    except ValueError:
        raise FaultError(
            f"--fault {text!r}: write SENSOR[:JOINT]:KIND:AT[:SIZE], "
            "e.g. encoder:1:stuck:4.0 or camera:occlusion:2.5"
        ) from None


def _figures(result: dict, args: argparse.Namespace) -> None:
    """--plot DIR: the two figures, through the folder guard (staged, then swapped in)."""
    out = Path(args.plot)
    with results_folder(out, "faults", {"seed": args.seed}, staged=True, force=args.force) as guard:
        draw_residuals(result, guard.path / "faults_residuals.png")
        draw_delay_curve(result, guard.path / "faults_delay_vs_false_alarms.png")
    for path in guard.kept:
        print(f"kept a file that was in the way as {path}")
    print(f"wrote {out / 'faults_residuals.png'}")
    print(f"wrote {out / 'faults_delay_vs_false_alarms.png'}")


def _faults(args: argparse.Namespace) -> int:
    if args.json:
        check_output(args.json, (".json",), "--json")
    if args.plot:
        check_folder(args.plot, "--plot")
    if args.fault:
        T = 6.0 if args.T is None else args.T
        result = run_scenario(
            [parse_fault(f) for f in args.fault], tuple(args.goal), args.plant, T, args.seed
        )
        for kind, row in result["rows"].items():
            print(f"{kind}: {row}")
    else:
        result = run_faults(args.plant, args.seed, quick=args.quick, T=args.T)
        print(format_rows(result))
        print(
            f"threshold: {result['threshold']['values']} (window {result['threshold']['window_ticks']} ticks)"
        )
        print("the claims:")
        print(format_claims(result))
        if args.plot:
            _figures(result, args)
    if args.json:
        write_json(args.json, stamp(public(result), seed=args.seed))
        print(f"wrote {args.json}")
    return 0


def register_faults_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "faults", help="sensor faults: detection, isolation and recovery with the AIC and u-AIC"
    )
    p.add_argument("--plant", choices=list(PLANTS), default="analytic")
    p.add_argument("--seed", type=seed_flag, default=0)
    p.add_argument("--json", help="write the results as JSON here")
    p.add_argument("--plot", help="write the two figures into this folder")
    add_force_flag(p)
    p.add_argument(
        "--quick", action="store_true", help="one healthy trial of each kind and one draw per fault (tests)"
    )
    p.add_argument(
        "--T",
        type=number_flag("--T", 0.0, MAX_T, low_open=True),
        help=f"run length in s, at most {MAX_T:g} (default 6, quick 3.5)",
    )
    p.add_argument(
        "--fault",
        action="append",
        help="run one scenario with this fault instead: SENSOR[:JOINT]:KIND:AT[:SIZE] (repeatable), "
        "e.g. encoder:1:stuck:4.0",
    )
    p.add_argument("--goal", type=float, nargs=2, default=(0.5, 0.3), help="the goal of a --fault run (rad)")
    p.set_defaults(func=_faults)
