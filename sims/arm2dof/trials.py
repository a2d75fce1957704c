"""The fixed trial draws of Table I, shipped as package data.

Two CSV files live in ``sims/arm2dof/data/`` (installed as ``factorgraph_ai.sims.arm2dof/data``), byte for
byte the draws published with the reference settings:

- ``table1_trials_no_collision.csv``: rows "AIC" and "u-AIC" (start 0, duration 0, no blocking);
- ``table1_trials_collision.csv``: rows "AIC + coll." and "u-AIC + coll.".

Columns: ``trial, goal_q1_rad, goal_q2_rad, collision_start_s, collision_duration_s``.
They are read through :mod:`importlib.resources`, so nothing outside the installed
package is touched at run time.
"""

from __future__ import annotations

import csv
import io
from importlib import resources

import numpy as np

from factorgraph_ai import ModelError

__all__ = ["load_trials", "load_trial_pair", "trials_filename", "TrialsFileError"]

_COLUMNS = ("trial", "goal_q1_rad", "goal_q2_rad", "collision_start_s", "collision_duration_s")


class TrialsFileError(ModelError, RuntimeError):
    """A packaged trial file is missing or not in the expected form (a ModelError, so the command
    line reports it in one line; still a RuntimeError for code that caught it as one)."""


def trials_filename(collision: bool) -> str:
    """Name of the packaged CSV holding the Table I draws with or without collision."""
    return "table1_trials_collision.csv" if collision else "table1_trials_no_collision.csv"


def _read_packaged(name: str, where: str) -> str:
    try:
        return (
            resources.files("factorgraph_ai.sims.arm2dof").joinpath("data", name).read_text(encoding="utf-8")
        )
    except (OSError, ModuleNotFoundError) as exc:
        raise TrialsFileError(f"cannot read the packaged trial file {where}: {exc}") from exc


def _parse_rows(text: str, where: str) -> np.ndarray:
    """The numbers of the CSV text, [N, 5] in the order of ``_COLUMNS``, after its header."""
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        raise TrialsFileError(f"the packaged trial file {where} is empty") from None
    if tuple(h.strip() for h in header) != _COLUMNS:
        raise TrialsFileError(
            f"the packaged trial file {where} has header {header!r}; expected {list(_COLUMNS)!r}"
        )
    rows = []
    for lineno, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(_COLUMNS):
            raise TrialsFileError(f"{where} line {lineno}: expected {len(_COLUMNS)} fields, got {len(row)}")
        try:
            rows.append([float(c) for c in row])
        except ValueError as exc:
            raise TrialsFileError(f"{where} line {lineno}: {exc}") from None
    if not rows:
        raise TrialsFileError(f"the packaged trial file {where} holds no trials")
    return np.asarray(rows, dtype=float)


def load_trials(collision: bool) -> dict[str, np.ndarray]:
    """Load the 100 fixed Table I trials.

    Returns a dict with
    ``goal`` [N, 2] (rad), ``collision_start`` [N] (s), ``collision_duration`` [N] (s)
    and ``trial`` [N] (the 1-based trial numbers of the file).

    Raises :class:`TrialsFileError` naming the file if it cannot be read or parsed.
    """
    name = trials_filename(bool(collision))
    where = f"factorgraph_ai.sims.arm2dof/data/{name}"
    a = _parse_rows(_read_packaged(name, where), where)
    if not np.all(np.isfinite(a)):
        raise TrialsFileError(f"{where} contains non-finite numbers")
    return {
        "trial": a[:, 0].astype(int),
        "goal": np.ascontiguousarray(a[:, 1:3]),
        "collision_start": np.ascontiguousarray(a[:, 3]),
        "collision_duration": np.ascontiguousarray(a[:, 4]),
    }


def load_trial_pair() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Both files' trials (without, with collision); they pair row by row, so their row counts
    and trial numbers must agree, else TrialsFileError naming both files."""
    free, coll = load_trials(collision=False), load_trials(collision=True)
    if len(free["trial"]) != len(coll["trial"]) or np.any(free["trial"] != coll["trial"]):
        raise TrialsFileError(
            f"the trial files {trials_filename(False)} ({len(free['trial'])} rows) and "
            f"{trials_filename(True)} ({len(coll['trial'])} rows) do not pair row by row; Table I "
            "runs trial k of both, so both must hold the same trial numbers"
        )
    return free, coll
