"""The seven flags every experiment command takes, defined once, and what they share.

``--plot PATH`` (its figure: .png, .svg or .pdf), ``--save PATH`` (the run's arrays, an .npz),
``--video PATH`` (a run rendered: .gif, or .mp4 with the [video] extra), ``--set KEY=VALUE`` and
``--config FILE`` (controller settings, through the validation layer of
:mod:`factorgraph_ai.sims.options` and :mod:`factorgraph_ai.sims.presets`), ``--json PATH`` (its
numbers) and ``--seed N``. :func:`add_experiment_flags` adds them with one help text each (a
command may say what its figure or video shows); :func:`check_experiment_outputs` checks every
output path before a run; :func:`command_settings` turns ``--config`` and ``--set`` into each
controller's options. tests/layout/test_cli_surface.py fails on an experiment command without
one of the seven (or an exception it lists with the reason).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from factorgraph_ai.files import save_arrays

from .options import add_settings_flag, parse_settings, settings_for
from .outputs import check_run_outputs, seed_flag
from .presets import load_config

__all__ = [
    "EXPERIMENT_FLAGS",
    "add_experiment_flags",
    "check_experiment_outputs",
    "command_settings",
    "save_result",
]

EXPERIMENT_FLAGS = ("--plot", "--save", "--video", "--set", "--config", "--json", "--seed")

_HELP = {
    "plot": "draw the run's figure to this .png, .svg or .pdf file",
    "save": "write the run's arrays to this .npz file (numpy.load reads it)",
    "video": "render the run offscreen to this .gif or .mp4 (.mp4 with the [video] extra)",
    "config": "a preset file (fgai tune's best.json, or TOML) tuning the controller it names",
    "json": "write the results as JSON here",
}


def add_experiment_flags(
    parser: argparse.ArgumentParser, helps: Mapping[str, str] | None = None, omit: Sequence[str] = ()
) -> None:
    """Add the seven flags to ``parser`` (``helps``: a command's own words for plot, save, video,
    config or json; ``omit``: flags a command defines itself, e.g. table1's ``--config``)."""
    words = {**_HELP, **(helps or {})}
    for name in ("plot", "save", "video", "config", "json"):
        if f"--{name}" not in omit:
            parser.add_argument(f"--{name}", help=words[name])
    if "--set" not in omit:
        add_settings_flag(parser)
    if "--seed" not in omit:
        parser.add_argument("--seed", type=seed_flag, default=0)  # help: cli_help.STANDARD_HELP


def check_experiment_outputs(args: argparse.Namespace) -> None:
    """Every file the run will write (--plot, --save, --json, --out, --video), checked before it starts."""
    check_run_outputs(args)
    if getattr(args, "video", None):
        from .panda.video import check_video_path  # MuJoCo's import: only when a video is asked for

        check_video_path(args.video)


def command_settings(args: argparse.Namespace, controllers: Sequence[str], plant: str) -> dict[str, dict]:
    """Each of ``controllers``' options from ``--config FILE`` (the file's controller must be one
    of them) and ``--set`` (which wins over the file), every key checked by the validation layer."""
    out: dict[str, dict] = {name: {} for name in controllers}
    if getattr(args, "config", None):
        config = load_config(args.config, plant=plant)
        if config.controller not in out:
            raise ValueError(
                f"--config {args.config}: this command runs {', '.join(controllers)}; "
                f"the file tunes {config.controller}"
            )
        out[config.controller].update(config.options)
        print(f"--config {args.config}: {config.controller} with {config.options}")
    for name, settings in settings_for(parse_settings(args.set), controllers, plant=plant).items():
        out[name].update(settings)
    return out


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    """Nested dicts and lists of a JSON-able result as flat "a/b/c" -> array-like entries."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            _flatten(f"{prefix}/{key}" if prefix else str(key), item, out)
    elif isinstance(value, (list, tuple)) and any(isinstance(v, (Mapping, list, tuple)) for v in value):
        for i, item in enumerate(value):
            _flatten(f"{prefix}/{i}", item, out)
    elif value is not None:
        out[prefix] = value


def save_result(path: str | os.PathLike, result: Mapping[str, Any], runs: Mapping[str, Any]) -> Path:
    """``--save`` of a command whose result is a table of numbers (a study, compare, faults): one
    .npz with every number of the result under ``result/...`` and each run's arrays under
    ``<title>/<name>`` (the format of ``fgai panda tracking --save``)."""
    arrays: dict[str, Any] = {}
    _flatten("result", dict(result), arrays)
    for title, run in runs.items():
        arrays.update({f"{title}/{key}": value for key, value in run.items() if not isinstance(value, dict)})
    return save_arrays(path, arrays)
