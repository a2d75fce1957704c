"""``fgai faults``: the fault experiment, or one run with the faults given as ``--fault``."""

from __future__ import annotations

import argparse
from pathlib import Path

from factorgraph_ai.checks import number_flag
from factorgraph_ai.files import write_json
from factorgraph_ai.provenance import stamp

from ..experiment_flags import add_experiment_flags, check_experiment_outputs, command_settings, save_result
from ..run_scope import run_scope
from .experiment import PLANTS, format_claims, format_rows, public, run_fault_goals, run_scenario
from .figures import draw_delay_curve, draw_residuals, draw_window_sweep
from .rules import RULES
from .run_files import recorded_traces, render_fault_video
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


def _one_scenario(args: argparse.Namespace) -> dict:
    """--fault ...: one scenario, both controllers (recorded when --save or --video asks)."""
    T = 6.0 if args.T is None else args.T
    result = run_scenario(
        [parse_fault(f) for f in args.fault],
        tuple(args.target),
        args.plant,
        T,
        args.seed,
        "reference" if args.goal == "both" else args.goal,
        args.rule,
        record=bool(args.save or args.video),
    )
    for kind, row in result["rows"].items():
        print(f"{kind}: {row}")
    return result


def _experiment(args: argparse.Namespace) -> dict[str, dict]:
    """The fault experiment under each goal schedule asked for, by schedule."""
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
    return runs


def _numbers(runs: dict[str, dict]) -> dict:
    """What --json writes: the one result without its in-memory runs, or each schedule's by name."""
    return public(next(iter(runs.values()))) if len(runs) == 1 else {g: public(r) for g, r in runs.items()}


def _run_files(args: argparse.Namespace, runs: dict[str, dict]) -> None:
    """--save (every recorded run's traces and the results' numbers) and --video (the first
    faulty scenario of the first goal schedule's u-AIC run, recovery by exclusion)."""
    if args.save:
        several = len(runs) > 1
        traces = {
            k: v for g, r in runs.items() for k, v in recorded_traces(r, f"{g}/" if several else "").items()
        }
        print(f"wrote {save_result(args.save, _numbers(runs), traces)}")
    if args.video:
        goal = tuple(args.target) if args.fault else None
        print(f"wrote {render_fault_video(next(iter(runs.values())), args.video, goal)}")


def _faults(args: argparse.Namespace) -> int:
    check_experiment_outputs(args)  # --plot, --save, --video and --json named before anything runs
    plant = "panda" if args.plant == "panda" else "arm2dof"
    with run_scope(command_settings(args, ("aic", "uaic"), plant)):
        runs = {"scenario": _one_scenario(args)} if args.fault else _experiment(args)
    _run_files(args, runs)
    if args.json:
        payload = _numbers(runs)
        write_json(args.json, stamp(payload, seed=args.seed))
        print(f"wrote {args.json}")
    return 0


FLAG_HELP = {
    "plot": "draw the residual figure to this .png, .svg or .pdf file (the delay and window-sweep "
    "figures beside it, as NAME_delay and NAME_window)",
    "save": "write every recorded run's per-tick traces (t, q, mu, ratio, stats; [ticks, scenario, ...]) "
    "under <controller>/<recovery>/... and the results' numbers under result/... to this .npz file",
    "video": "render the first faulty scenario of the u-AIC's run with recovery by exclusion, at real time, "
    "to this .gif or .mp4 (the 2-DOF arm as two links with its goal as a ghost; the Panda in MuJoCo)",
    "config": "a preset file (fgai tune's best.json, or TOML) tuning the AIC or the u-AIC; its options go "
    "over the experiment's calibrated settings",
}


def register_faults_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "faults", help="sensor faults: detection, isolation and recovery with the AIC and u-AIC"
    )
    p.add_argument("--plant", choices=list(PLANTS), default="analytic")
    add_experiment_flags(p, FLAG_HELP)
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
