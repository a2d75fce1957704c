"""``fgai faults``: the fault experiment, or one run with the faults given as ``--fault``."""

from __future__ import annotations

import argparse
from pathlib import Path

from factorgraph_ai.files import write_json
from factorgraph_ai.provenance import stamp

from .experiment import PLANTS, format_claims, format_rows, public, run_faults, run_scenario
from .figures import draw_delay_curve, draw_residuals
from .spec import Fault, FaultError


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


def _faults(args: argparse.Namespace) -> int:
    if args.fault:
        result = run_scenario(
            [parse_fault(f) for f in args.fault], tuple(args.goal), args.plant, args.T or 6.0, args.seed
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
            out = Path(args.plot)
            print(f"wrote {draw_residuals(result, out / 'faults_residuals.png')}")
            print(f"wrote {draw_delay_curve(result, out / 'faults_delay_vs_false_alarms.png')}")
    if args.json:
        write_json(args.json, stamp(public(result), seed=args.seed))
        print(f"wrote {args.json}")
    return 0


def register_faults_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "faults", help="sensor faults: detection, isolation and recovery with the AIC and u-AIC"
    )
    p.add_argument("--plant", choices=list(PLANTS), default="analytic")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write the results as JSON here")
    p.add_argument("--plot", help="write the two figures into this folder")
    p.add_argument(
        "--quick", action="store_true", help="one healthy trial of each kind and one draw per fault (tests)"
    )
    p.add_argument("--T", type=float, help="run length in s (default 6, quick 3.5)")
    p.add_argument(
        "--fault",
        action="append",
        help="run one scenario with this fault instead: SENSOR[:JOINT]:KIND:AT[:SIZE] (repeatable), "
        "e.g. encoder:1:stuck:4.0",
    )
    p.add_argument("--goal", type=float, nargs=2, default=(0.5, 0.3), help="the goal of a --fault run (rad)")
    p.set_defaults(func=_faults)
