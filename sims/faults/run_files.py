"""``fgai faults --save`` and ``--video``: the fault runs' arrays, and one faulty run rendered.

The experiment runs many scenarios as one batch per controller and recovery; the runs it
records (recovery by exclusion and no recovery, for the figures) hold per-tick traces
``[ticks, scenarios, ...]``: ``t``, ``q``, ``mu``, ``ratio``, ``stats``. ``--save`` writes them
all; ``--video`` renders the first faulty scenario of the u-AIC's run with recovery by
exclusion (the run whose isolation and recovery the claims judge): the 2-DOF arm drawn as
two links with its goal as a grey ghost, the Panda through MuJoCo's offscreen renderer.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["first_faulty_row", "recorded_traces", "render_fault_video"]

#: the run --video renders: the controller and the recovery of the claims
VIDEO_RUN = ("u-AIC", "exclude")


def first_faulty_row(result: dict) -> int:
    """The batch row of the first scenario with a fault (0 for a ``--fault`` run: its one scenario)."""
    rows = result.get("scenarios")
    if rows is None:
        return 0
    return next(b for b, s in enumerate(rows) if s["fault"] is not None)


def recorded_traces(result: dict, prefix: str = "") -> dict[str, dict]:
    """Each recorded run's traces, by ``"[prefix/]<controller>/<recovery>"``."""
    out = {}
    for kind, runs in result.get("_runs", {}).items():
        for recovery, run in runs.items():
            if run.traces:
                out[f"{prefix}{kind}/{recovery}"] = dict(run.traces)
    return out


def render_fault_video(
    result: dict, path: str | os.PathLike, goal: ArrayLike | None = None, fps: float = 30
) -> Path:
    """The first faulty scenario of the u-AIC's run (recovery by exclusion) as a video at real
    time; ``goal``: the ghost's pose (default: the scenario's goal)."""
    from ..arm2dof.video import write_arm_video
    from ..panda.video import render_video

    b = first_faulty_row(result)
    traces: dict[str, Any] = result["_runs"][VIDEO_RUN[0]][VIDEO_RUN[1]].traces
    t, q = np.asarray(traces["t"]), np.asarray(traces["q"])[:, b, :]
    if goal is None:
        goal = result["scenarios"][b]["goal"]
    if q.shape[1] == 7:  # the Panda
        dt = float(t[1] - t[0])
        reference = np.broadcast_to(np.asarray(goal, float), q.shape)  # the goal pose as the ghost
        traj = {"t": t, "q": q, "reference": reference}
        return render_video(traj, "builtin", path, fps=fps, seconds=float(t[-1] + dt - t[0]))
    return write_arm_video(t, q, goal, path, fps)
