"""``fgai panda tracking | interaction | collision | compare``: the Panda experiments from the
command line, and ``fgai panda <study> --json PATH [--plot PATH] [--quick]`` for each study of
a paper claim (:data:`~factorgraph_ai.sims.panda.studies.STUDIES`: feedforward, disturbance,
aic-tuning, integral, initial-conditions, observability, jerk). Every one of them takes the seven
shared flags (:mod:`factorgraph_ai.sims.experiment_flags`); a study and compare run inside a
:func:`~factorgraph_ai.sims.run_scope.run_scope`, so --set / --config reach every controller they
build and --save / --video get their first run.

The three experiment commands are one table (:data:`EXPERIMENTS`): each row says how to run
the experiment and which metrics to print and write; one handler serves them all.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from factorgraph_ai.files import write_json
from factorgraph_ai.models import CONTROLLERS
from factorgraph_ai.provenance import stamp

from ..experiment_flags import add_experiment_flags, check_experiment_outputs, command_settings, save_result
from ..options import add_controller_flag, parse_settings, settings_for
from ..outputs import save_runs
from ..presets import load_config
from ..run_scope import run_scope
from .compare import COMPARED, compare, format_compare
from .controllers import panda_controller
from .experiments import collision, interaction, tracking
from .figures import draw_collision_figure, draw_interaction_figure, draw_tracking_figure
from .model import load_panda
from .studies import STUDIES
from .studies.figures import two_metric_bars

MODEL_HELP = (
    "builtin (default), menagerie (MuJoCo Menagerie's Panda, through the mujoco-menagerie or "
    "robot_descriptions package and the network, or MUJOCO_MENAGERIE_PATH), "
    "or a path to an MJCF whose position servos become torque motors"
)


def _joints(args: argparse.Namespace) -> tuple[int, ...]:
    return (1, 2, 3) if getattr(args, "joints", "1") == "1-3" else (1,)


def _run_tracking(controller, args):
    return tracking(controller, joints=_joints(args), seed=args.seed, model=args.model)


def _run_interaction(controller, args):
    return interaction(controller, seed=args.seed, model=args.model)


def _run_collision(controller, args):
    return collision(controller, seed=args.seed, model=args.model)


@dataclass(frozen=True)
class ExperimentCommand:
    """One ``fgai panda`` experiment command: how to run it and what it reports."""

    help: str
    run: Callable
    keys: tuple[str, ...]
    per_joint: bool
    header: Callable[[argparse.Namespace, dict], str]
    draw: Callable[[dict, Path], Path]
    json_extra: tuple[str, ...] = ()


EXPERIMENTS = {
    "tracking": ExperimentCommand(
        "joint 1 (or 1-3) follows 0.3 cos(t)",
        _run_tracking,
        ("rmse_after_4s", "peak_torque", "rms_jerk"),
        True,
        lambda a, m: f"tracking, controller {a.controller}, joints {a.joints} (per joint 1..7)",
        draw_tracking_figure,
    ),
    "interaction": ExperimentCommand(
        "a scripted person pushes, pulls and holds the arm",
        _run_interaction,
        ("overshoot_rad", "peak_torque_hold", "time_at_limit_s"),
        True,
        lambda a, m: f"interaction, controller {a.controller} (per joint 1..7)",
        draw_interaction_figure,
    ),
    "collision": ExperimentCommand(
        "a reach blocked by an obstacle for a while (Table I's metrics)",
        _run_collision,
        ("e_ss", "t_s", "overshoot_pct", "rmse_belief", "contact_time_s"),
        False,
        lambda a, m: (
            f"collision with an obstacle, controller {a.controller} (joint {m['joint']} for stepinfo)"
        ),
        draw_collision_figure,
        json_extra=("joint", "settled"),
    ),
}


def _print_metrics(spec: ExperimentCommand, args, metrics: dict) -> None:
    print(spec.header(args, metrics))
    for key in spec.keys:
        if spec.per_joint:
            print(f"  {key:<18}" + " ".join(f"{v:9.4g}" for v in np.asarray(metrics[key])))
        else:
            print(f"  {key:<16}{metrics[key]:10.4g}")


def _json_payload(spec: ExperimentCommand, args, metrics: dict) -> dict:
    values = {k: np.asarray(metrics[k]).tolist() if spec.per_joint else float(metrics[k]) for k in spec.keys}
    return {"controller": args.controller, **{k: metrics[k] for k in spec.json_extra}, **values}


def _view(traj: dict, model: str) -> None:
    """Replay a run in MuJoCo's passive viewer at real time (needs a display)."""
    if not os.environ.get("DISPLAY"):
        raise SystemExit("fgai: --view needs a display (DISPLAY is not set); use --video PATH.gif instead")
    import mujoco.viewer  # only here: the viewer module wants a display

    m = load_panda(model).model
    data = mujoco.MjData(m)
    with mujoco.viewer.launch_passive(m, data) as viewer:
        for q in traj["q"][::10]:
            data.qpos[:7] = q
            mujoco.mj_forward(m, data)
            viewer.sync()
            time.sleep(0.01)


def _render(traj: dict, model: str, path: str) -> None:
    """--video PATH (GIF, or MP4 through imageio-ffmpeg) offscreen: the run's first 4 s at real time."""
    from .video import render_video  # needs an offscreen GL context: only when asked

    seconds = min(4.0, float(traj["t"][-1]))
    print(f"wrote {render_video(traj, model, path, fps=30, seconds=seconds)}")


def _pictures(args, traj: dict) -> None:
    """--video PATH offscreen; --view the passive viewer."""
    if args.video:
        _render(traj, args.model, args.video)
    if args.view:
        _view(traj, args.model)


def _run_files(spec: ExperimentCommand, args: argparse.Namespace, traj: dict) -> None:
    """--plot (the experiment's figure for this controller) and --save (the run's arrays)."""
    title = CONTROLLERS[args.controller].title
    if args.plot:
        print(f"wrote {spec.draw({title: traj}, Path(args.plot))}")
    if args.save:
        print(f"wrote {save_runs(args.save, {title: traj})}")


def _tuned_controller(args):
    """--controller with its Panda preset, or --config PATH: a preset file's controller and options."""
    options: dict = {}
    if args.config is not None:
        config = load_config(args.config, plant="panda")
        if args.controller not in (None, config.controller):
            raise ValueError(
                f"--controller {args.controller} and --config {args.config} ({config.controller}) disagree"
            )
        args.controller, options = config.controller, dict(config.options)
        print(f"--config {args.config}: {config.controller} with {config.options}")
    args.controller = args.controller or "uaic"
    options.update(settings_for(parse_settings(args.set), (args.controller,), plant="panda")[args.controller])
    return panda_controller(args.controller, model=args.model, **options)


def _experiment(args) -> int:
    spec = EXPERIMENTS[args.experiment]
    check_experiment_outputs(args)
    controller = _tuned_controller(args)
    traj, metrics = spec.run(controller, args)
    _run_files(spec, args, traj)
    _pictures(args, traj)
    _print_metrics(spec, args, metrics)
    if args.json:
        write_json(args.json, stamp(_json_payload(spec, args, metrics), seed=args.seed))
    return 0


def _scoped_run(args, controllers, work):
    """``work()`` inside a run scope with --set / --config for ``controllers``; keeps the first
    run when --video or --save asks for it. Returns (result, first run or None)."""
    settings = command_settings(args, controllers, "panda")
    with run_scope(settings, keep_first_run=bool(args.video or args.save)) as scope:
        result = work()
    for name, keys in scope.overridden.items():
        lost = ", ".join(sorted(keys))
        print(f"note: {name}'s {lost} from --set / --config lost to the values this command sets itself")
    return result, scope.first_run


def _scoped_files(args, result: dict, first_run: dict | None) -> None:
    """--save: the result's numbers and the first run's arrays; --video: the first run."""
    runs = {"first_run": first_run} if first_run is not None else {}
    if args.save:
        print(f"wrote {save_result(args.save, result, runs)}")
    if args.video:
        if first_run is None:
            print(f"--video {args.video}: the command simulated no Panda run; nothing to render")
        else:
            _render(first_run, "builtin", args.video)


COMPARE_TITLE = "Every controller on the Panda: tracking error and overshoot after release"


def _compare(args) -> int:
    check_experiment_outputs(args)
    result, first_run = _scoped_run(args, COMPARED, lambda: compare(args.seed))
    print(format_compare(result))
    if args.json:
        write_json(args.json, stamp(result, seed=args.seed))
    if args.plot:
        print(f"wrote {two_metric_bars(result, args.plot, 'tracking_rmse', 'overshoot_rad', COMPARE_TITLE)}")
    _scoped_files(args, result, first_run)
    return 0


def _study(args) -> int:
    """One claim's study: run it, print its verdict, write its JSON, figure, arrays and video if asked."""
    study = STUDIES[args.experiment]
    check_experiment_outputs(args)
    result, first_run = _scoped_run(args, study.controllers, lambda: study.run(args.seed, args.quick))
    print(f"{args.experiment}: {study.words}")
    for claim in study.claims(result):
        print("  " + claim.text())
    if args.json:
        write_json(args.json, stamp(result, seed=args.seed))
    if args.plot:
        print(f"wrote {study.draw(result, args.plot)}")
    _scoped_files(args, result, first_run)
    return 0


#: what --save and --video mean on a study and on compare, which run many controllers
SCOPED_HELP = {
    "save": "write the results' numbers (under result/...) and the first run's arrays (under first_run/...) "
    "to this .npz file (numpy.load reads it)",
    "video": "render the first run simulated (the study's first controller on its first experiment) "
    "offscreen to this .gif or .mp4",
    "config": "a preset file (fgai tune's best.json, or TOML) tuning the one controller it names; the "
    "values a study sweeps itself win over it",
}


def _add_study(psub, name: str) -> argparse.ArgumentParser:
    q = psub.add_parser(name, help=STUDIES[name].help)
    add_experiment_flags(
        q, {**SCOPED_HELP, "plot": "draw the study's figure to this .png, .svg or .pdf file"}
    )
    q.add_argument("--quick", action="store_true", help="short runs and fewer values (for tests)")
    q.set_defaults(func=_study)
    return q


def _add_compare(psub) -> argparse.ArgumentParser:
    c = psub.add_parser("compare", help="every controller on tracking and interaction, one table")
    helps = {**SCOPED_HELP, "plot": "draw the tracking RMSE and the overshoot of every controller (bars) "
             "to this .png, .svg or .pdf file"}  # fmt: skip
    add_experiment_flags(c, helps)
    c.set_defaults(func=_compare)
    return c


def _add_experiment(psub, name: str, spec: ExperimentCommand) -> argparse.ArgumentParser:
    q = psub.add_parser(name, help=spec.help)
    add_controller_flag(q, "panda")
    if name == "tracking":
        q.add_argument("--joints", choices=["1", "1-3"], default="1")
    q.add_argument("--model", default="builtin", help=MODEL_HELP)
    helps = {"config": "a preset file (fgai tune's best.json, or TOML): its controller and options",
             "json": "write the metrics here"}  # fmt: skip
    add_experiment_flags(q, helps)
    q.add_argument("--view", action="store_true", help="replay the run in MuJoCo's viewer (needs a display)")
    q.set_defaults(func=_experiment)
    return q


def register_panda_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``fgai panda ...`` to the ``fgai`` parser's subcommands."""
    p = sub.add_parser("panda", help="Franka Panda experiments in MuJoCo")
    psub = p.add_subparsers(dest="experiment", required=True)
    for name, spec in EXPERIMENTS.items():
        _add_experiment(psub, name, spec)
    _add_compare(psub)
    for name in STUDIES:
        _add_study(psub, name)
