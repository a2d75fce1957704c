"""``fgai faults``: the fault experiment, or one run with the faults given as ``--fault``."""

from __future__ import annotations

import argparse
from pathlib import Path

from factorgraph_ai.checks import number_flag
from factorgraph_ai.files import write_json
from factorgraph_ai.provenance import stamp

from ..outputs import check_run_outputs, seed_flag
from .experiment import PLANTS, format_claims, format_rows, public, run_fault_goals, run_scenario
from .figures import draw_delay_curve, draw_residuals, draw_window_sweep
from .rules import RULES
from .setup import CAMERAS
from .spec import Fault, FaultError
from .supervisor import CONFIRM_TIME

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


def _print_result(result: dict, plot: str | None) -> None:
    print(format_rows(result))
    th = result["threshold"]
    print(f"threshold: {th['values']} (window {th['window_ticks']} ticks); parity: {result['parity']}")
    print("the claims:")
    print(format_claims(result))
    if plot:
        for path in draw_figures(result, Path(plot)):
            print(f"wrote {path}")


def draw_figures(result: dict, plot: Path) -> list[Path]:
    """``--plot FILE`` (.png, .svg or .pdf): the residual figure at FILE (the goal schedule added to
    its name unless it is the reference), the delay and window-sweep figures beside it."""
    stem = plot.stem if result["goal"] == "reference" else f"{plot.stem}_{result['goal']}"
    named = lambda tail: plot.with_name(stem + tail + plot.suffix)  # noqa: E731
    return [
        draw_residuals(result, named("")),
        draw_delay_curve(result, named("_delay")),
        draw_window_sweep(result, named("_window")),
    ]


def _faults(args: argparse.Namespace) -> int:
    check_run_outputs(args)  # --plot and --json named before anything runs
    if args.fault:
        T = 6.0 if args.T is None else args.T
        result = run_scenario(
            [parse_fault(f) for f in args.fault],
            tuple(args.target),
            args.plant,
            T,
            args.seed,
            "reference" if args.goal == "both" else args.goal,
            args.rule,
        )
        for kind, row in result["rows"].items():
            print(f"{kind}: {row}")
    else:
        goals = ("reference", "step") if args.goal == "both" else (args.goal,)
        options = dict(
            quick=args.quick, T=args.T, rule=args.rule, duration=args.duration, confirm=args.confirm,
            camera=args.camera,
        )  # fmt: skip
        runs = run_fault_goals(args.plant, args.seed, goals, **options)  # one batch for every goal
        for goal, result in runs.items():
            print(
                f"-- goals: {goal}"
                + (" (the claims are judged here)" if goal == "reference" else " (stress test)")
            )
            _print_result(result, args.plot)
        result = runs[goals[0]] if len(goals) == 1 else {g: public(r) for g, r in runs.items()}
    if args.json:
        payload = result if args.fault or "rows" not in result else public(result)
        write_json(args.json, stamp(payload, seed=args.seed))
        print(f"wrote {args.json}")
    return 0


def register_faults_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "faults", help="sensor faults: detection, isolation and recovery with the AIC and u-AIC"
    )
    p.add_argument("--plant", choices=list(PLANTS), default="analytic")
    p.add_argument("--seed", type=seed_flag, default=0)
    p.add_argument("--json", help="write the results as JSON here")
    p.add_argument(
        "--plot",
        help="draw the residual figure to this .png, .svg or .pdf file (the delay and window-sweep "
        "figures beside it, as NAME_delay and NAME_window)",
    )
    p.add_argument(
        "--quick", action="store_true", help="one healthy trial of each kind and one draw per fault (tests)"
    )
    p.add_argument(
        "--T",
        type=number_flag("--T", 0.0, MAX_T, low_open=True),
        help=f"run length in s, at most {MAX_T:g} (default 6, quick 3.5; the Panda 3, quick 2)",
    )
    p.add_argument(
        "--goal",
        choices=("reference", "step", "both"),
        default="reference",
        help="goal schedule: a minimum-jerk reference (the claims are judged on it), the Table I "
        "steps (a stress test), or both",
    )
    p.add_argument(
        "--duration",
        type=number_flag("--duration", 0.0, MAX_T, low_open=True),
        help="the reference's duration in s (default 1 arm, 2 Panda)",
    )
    p.add_argument("--rule", choices=list(RULES), default="per-tick", help="the residual rule")
    p.add_argument(
        "--confirm",
        type=number_flag("--confirm", 0.0, MAX_T),
        default=CONFIRM_TIME,
        help="how long an isolation holds before recovery (s)",
    )
    p.add_argument(
        "--camera",
        choices=list(CAMERAS),
        default="planar",
        help="the camera (planar 2 mm, or the authors' 3-D +-1 cm)",
    )
    p.add_argument(
        "--fault",
        action="append",
        help="run one scenario with this fault instead: SENSOR[:JOINT]:KIND:AT[:SIZE] (repeatable), "
        "e.g. encoder:1:stuck:4.0",
    )
    p.add_argument(
        "--target", type=float, nargs=2, default=(0.5, 0.3), help="the goal position of a --fault run (rad)"
    )
    p.set_defaults(func=_faults)
