"""Videos of 2-DOF arm runs (``fgai figure collision --video``, ``fgai faults --video``): the arm
drawn as two links with its goal pose as a grey ghost (the Gymnasium env's
:class:`~factorgraph_ai.sims.env_render.ArmDrawer`), at real time: frame k shows the tick nearest
t_0 + k / fps, so a clip of a T s run at 30 fps has round(30 T) frames."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["arm_frames", "write_arm_video"]


def arm_frames(t: np.ndarray, q: np.ndarray, goal: ArrayLike, fps: float = 30) -> list[np.ndarray]:
    """RGB frames of the run (``t`` [N] in s, ``q`` [N, 2] in rad) at real time and ``fps``."""
    from ..env_render import ArmDrawer
    from .plant import Arm2DofParams

    params = Arm2DofParams()
    drawer = ArmDrawer(params.L1, params.L2)
    t = np.asarray(t, float)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    n_frames = max(1, int(round((t[-1] + dt - t[0]) * fps)))
    ticks = np.minimum(np.round(np.arange(n_frames) / fps / dt).astype(int), len(t) - 1)
    return [drawer.frame(np.asarray(q)[k], np.asarray(goal, float), float(t[k])) for k in ticks]


def write_arm_video(
    t: np.ndarray, q: np.ndarray, goal: ArrayLike, path: str | os.PathLike, fps: float = 30
) -> Path:
    """The run as a .gif (or .mp4 with the [video] extra) at ``path``, atomically."""
    from ..panda.video import write_video

    return write_video(arm_frames(t, q, goal, fps), path, fps)
