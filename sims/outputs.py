"""The files a command writes for a run you can look at: checked before the run, written after.

``--plot PATH`` (a .png, .svg or .pdf figure), ``--save PATH`` (an .npz of the run's arrays) and
``--video PATH`` (see :func:`factorgraph_ai.sims.panda.video.check_video_path`) are checked
for their format and folder before any simulation starts, so a typo never costs a run.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

import numpy as np

from factorgraph_ai.checks import count_flag
from factorgraph_ai.files import save_arrays

__all__ = [
    "check_output",
    "check_folder",
    "seed_flag",
    "save_runs",
    "add_run_outputs",
    "check_run_outputs",
    "add_force_flag",
]

FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def check_output(path: str | os.PathLike, suffixes: tuple[str, ...], flag: str) -> Path:
    """``path`` as a Path, or a ValueError naming ``flag`` when its suffix or folder is wrong."""
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        names = ", ".join(suffixes[:-1]) + f" or {suffixes[-1]}" if len(suffixes) > 1 else suffixes[0]
        raise ValueError(f"{flag} {path}: use a file name ending in {names}")
    folder = path.parent if str(path.parent) else Path(".")
    existing = next((p for p in (folder, *folder.parents) if p.exists()), Path("."))
    if not existing.is_dir() or not os.access(existing, os.W_OK):
        raise ValueError(f"{flag} {path}: the folder {existing} cannot be written")
    return path


def check_folder(path: str | os.PathLike, flag: str) -> Path:
    """``path`` as a Path, or a ValueError naming ``flag`` when it is a file or cannot be written."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{flag} {path}: this is a file, not a folder; give a folder to write into")
    existing = next((p for p in (path, *path.parents) if p.exists()), Path("."))
    if not existing.is_dir() or not os.access(existing, os.W_OK):
        raise ValueError(f"{flag} {path}: the folder {existing} cannot be written")
    return path


def seed_flag(text: str) -> int:
    """--seed: a whole number from 0 to 2**32 - 1 (what numpy's generators take), naming the flag."""
    return count_flag("--seed", 0, 2**32 - 1)(text)


def add_force_flag(parser: argparse.ArgumentParser) -> None:
    """``--force`` on a command that writes a results folder (see factorgraph_ai.folders)."""
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into a folder that holds other files (they are kept; one in the way is renamed "
        "aside to NAME.fgai-kept-TIME)",
    )


def save_runs(path: str | os.PathLike, runs: dict[str, Any]) -> Path:
    """One .npz of several runs: each run's arrays under ``"<title>/<name>"``. A run is a dict of
    arrays (the Panda's ``run``) or an object with ``to_dict()``-like fields (a 2-DOF Trajectory)."""
    arrays: dict[str, Any] = {}
    for title, run in runs.items():
        fields = run if isinstance(run, dict) else _fields(run)
        for name, value in fields.items():
            if isinstance(value, (np.ndarray, list, tuple, int, float, str, bool, np.generic)):
                arrays[f"{title}/{name}"] = value
    return save_arrays(path, arrays)


def _fields(run: Any) -> dict[str, Any]:
    from dataclasses import fields

    return {f.name: getattr(run, f.name) for f in fields(run) if f.name != "extra"}


def add_run_outputs(parser: argparse.ArgumentParser) -> None:
    """``--plot PATH`` and ``--save PATH`` on a command that runs experiments."""
    parser.add_argument("--plot", help="draw the run's figure to this .png, .svg or .pdf file")
    parser.add_argument("--save", help="write the run's arrays to this .npz file (numpy.load reads it)")


def check_run_outputs(args: argparse.Namespace) -> None:
    """Check --plot, --save, --json and --out (a folder) before the run."""
    if getattr(args, "json", None):
        check_output(args.json, (".json",), "--json")
    if getattr(args, "out", None):
        check_folder(args.out, "--out")
    if getattr(args, "plot", None):
        check_output(args.plot, FIGURE_SUFFIXES, "--plot")
    if getattr(args, "save", None):
        check_output(args.save, (".npz",), "--save")
