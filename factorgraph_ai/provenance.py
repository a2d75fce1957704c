"""Where a result came from: the versions, the commit, the seed, the command and the date.

Every JSON result and report the toolkit writes carries :func:`provenance` under the key
``"provenance"`` (see :func:`stamp`), so a number can always be traced to the code and the
settings that produced it.
"""

from __future__ import annotations

import datetime
import platform
import shlex
import subprocess
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["provenance", "stamp", "git_commit", "set_command"]

_PACKAGES = ("numpy", "mujoco", "gtsam")
#: The command line ``fgai`` was given in this process (set by its ``main``), else None.
_command: str | None = None


def set_command(argv: list[str]) -> None:
    """Record the ``fgai`` command line being run, for the results it writes."""
    global _command
    _command = shlex.join(["fgai", *argv])


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The commit of the checkout this package runs from, or None outside a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and len(commit) == 40 else None


def provenance(seed: int | None = None, command: str | None = None) -> dict[str, Any]:
    """``{"version", "git_commit" (in a checkout), "python", "numpy", "mujoco", "gtsam", "seed",
    "command", "date"}``; ``command`` defaults to this process's command line."""
    from . import __version__

    record: dict[str, Any] = {"version": __version__}
    commit = git_commit()
    if commit is not None:
        record["git_commit"] = commit
    record["python"] = platform.python_version()
    record.update({name: _version(name) for name in _PACKAGES})
    record["seed"] = seed
    if command is None:  # the fgai command line when one runs, else this process's
        command = _command or shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]])
    record["command"] = command
    record["date"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    return record


def stamp(payload: dict, seed: int | None = None, command: str | None = None) -> dict:
    """``payload`` with its provenance added under ``"provenance"`` (a new dict)."""
    return {**payload, "provenance": provenance(seed, command)}
