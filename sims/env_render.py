"""Frames for the Gymnasium environments: ``render_mode="rgb_array"`` and ``"human"``.

The Panda is drawn by MuJoCo's offscreen renderer (MUJOCO_GL=egl on a machine with no display),
from the default view of :mod:`factorgraph_ai.sims.panda.video`; the 2-DOF arm (whose analytic
plant has no MuJoCo model) is drawn with matplotlib as two links in its vertical plane, with the
goal pose as a ghost. ``"human"`` shows the same frames in a matplotlib window and needs a display.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

__all__ = [
    "RENDER_MODES",
    "available_render_modes",
    "RENDER_FPS",
    "check_render_mode",
    "ArmDrawer",
    "PandaDrawer",
    "HumanWindow",
]

RENDER_MODES = ("rgb_array", "human")


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def available_render_modes() -> list[str]:
    """The modes ``metadata["render_modes"]`` lists: "human" only where a display exists (so that
    gymnasium's checker, which opens every listed mode, does not open a window on a server)."""
    return [m for m in RENDER_MODES if m != "human" or has_display()]


#: The frame rate ``metadata["render_fps"]`` states: one frame per ~33 control ticks at 1 kHz.
RENDER_FPS = 30


def check_render_mode(render_mode: str | None) -> str | None:
    """``render_mode`` if it is one Gymnasium knows here, else a ValueError saying which are."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
    if render_mode == "human" and not has_display():
        raise ValueError(
            "render_mode='human' needs a display (DISPLAY is not set); "
            "use render_mode='rgb_array' and gymnasium.wrappers.RecordVideo to record instead"
        )
    return render_mode


class ArmDrawer:
    """RGB frames [height, width, 3] of the 2-DOF arm at joint angles q (q1 from the horizontal)."""

    def __init__(self, L1: float, L2: float, width: int = 320, height: int = 320) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.L1, self.L2 = L1, L2
        self.figure = Figure(figsize=(width / 80, height / 80), dpi=80)
        self.canvas = FigureCanvasAgg(self.figure)
        self.axes = self.figure.add_axes((0, 0, 1, 1))
        reach = 1.1 * (L1 + L2)
        self.axes.set_xlim(-reach, reach)
        self.axes.set_ylim(-reach, reach)
        self.axes.set_aspect("equal")
        self.axes.axis("off")
        (self.ghost,) = self.axes.plot([], [], "-", lw=6, color="0.8", solid_capstyle="round")
        (self.links,) = self.axes.plot([], [], "-o", lw=6, color="tab:blue", solid_capstyle="round")
        self.label = self.axes.text(0.03, 0.95, "", transform=self.axes.transAxes, fontsize=9)

    def _points(self, q: np.ndarray) -> tuple[list[float], list[float]]:
        elbow = self.L1 * np.array([np.cos(q[0]), np.sin(q[0])])
        tip = elbow + self.L2 * np.array([np.cos(q[0] + q[1]), np.sin(q[0] + q[1])])
        return [0.0, elbow[0], tip[0]], [0.0, elbow[1], tip[1]]

    def frame(self, q: np.ndarray, goal: np.ndarray, t: float) -> np.ndarray:
        self.ghost.set_data(*self._points(goal))
        self.links.set_data(*self._points(q))
        self.label.set_text(f"t = {t:5.2f} s")
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


class PandaDrawer:
    """RGB frames of a running PandaSim through MuJoCo's offscreen renderer (made on first use)."""

    def __init__(self, width: int = 400, height: int = 300) -> None:
        self.width, self.height = width, height
        self.renderer: Any = None
        self.model: Any = None

    def frame(self, sim: Any) -> np.ndarray:
        import mujoco

        from .panda.video import DEFAULT_VIEW

        if self.renderer is None or self.model is not sim.model:
            self.close()
            self.model = sim.model
            self.renderer = mujoco.Renderer(sim.model, height=self.height, width=self.width)
            self.camera = mujoco.MjvCamera()
            mujoco.mjv_defaultFreeCamera(sim.model, self.camera)
            self.camera.lookat[:] = DEFAULT_VIEW["lookat"]
            for key in ("distance", "azimuth", "elevation"):
                setattr(self.camera, key, DEFAULT_VIEW[key])
        self.renderer.update_scene(sim.data, camera=self.camera)
        return self.renderer.render().copy()

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None


class HumanWindow:
    """A matplotlib window that shows each frame (``render_mode="human"``)."""

    def __init__(self) -> None:
        self.image: Any = None

    def show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        if self.image is None:
            self.figure = plt.figure()
            self.image = self.figure.add_axes((0, 0, 1, 1)).imshow(frame)
            self.figure.axes[0].axis("off")
        else:
            self.image.set_data(frame)
        plt.pause(1.0 / RENDER_FPS)

    def close(self) -> None:
        if self.image is not None:
            import matplotlib.pyplot as plt

            plt.close(self.figure)
            self.image = None
