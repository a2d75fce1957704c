"""Offscreen videos of Panda trajectories (GIF, or MP4 when an encoder exists). Never opens a window.

``render_video(trajectory, model, "out.gif")`` replays a trajectory from
:func:`factorgraph_ai.sims.panda.run`: the arm (from the recorded q), a translucent ghost of the
reference pose, the obstacle while it is enabled, an arrow for the applied external force
(pointing at the pushed link's centre of mass, length 1.5 cm per N) and a green ball on the
elbow while the arm is held.

GL backend: MuJoCo picks it when it is first imported. On a machine without a display this
module (like :mod:`factorgraph_ai.sims.panda`) sets ``MUJOCO_GL=egl`` before importing MuJoCo
unless the variable is already set (or MuJoCo was imported first). If this process cannot
render (its backend fails, or it is GLFW without a display, which can abort the process
rather than raise, so it is not tried), the frames are rendered in a child process with
``MUJOCO_GL=egl``, then ``osmesa`` (software); if all fail, the error names each attempt.
Shadows and reflections are off by default (``fast=True``): with software GL they cost ~5x
per frame. GIFs are written with Pillow (a matplotlib dependency); MP4 with the ffmpeg binary that
imageio-ffmpeg ships (the ``[video]`` extra), so no system ffmpeg is needed.
"""

from __future__ import annotations

import copy
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from factorgraph_ai.files import atomic_path

__all__ = [
    "render_video",
    "render_frames",
    "write_video",
    "gl_backend",
    "check_video_path",
    "gif_frame_durations",
    "VIDEO_FORMATS",
]

ARROW_RGBA = np.array([0.95, 0.15, 0.1, 1.0], np.float32)
HOLD_RGBA = np.array([0.1, 0.75, 0.3, 0.8], np.float32)
GHOST_ALPHA = 0.12
METRES_PER_NEWTON = 0.015
#: The default free camera: 45 degrees between the arm's vertical plane at the base pose and the
#: horizontal push direction, so that both the arm and the force arrow read well.
DEFAULT_VIEW = dict(lookat=(0.3, 0.1, 0.5), distance=1.6, azimuth=164.0, elevation=-18.0)
#: Backends tried in a child process when the one this process imported MuJoCo with fails.
FALLBACK_BACKENDS = ("egl", "osmesa")


def gl_backend() -> str:
    """The GL backend MuJoCo loaded in this process: 'egl', 'osmesa', 'glfw', 'cgl' or 'none'."""
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # older MuJoCo layouts
        from mujoco import gl_context
    module = getattr(getattr(gl_context, "GLContext", None), "__module__", "") or ""
    for name in ("egl", "osmesa", "glfw", "cgl"):
        if module.split(".")[-1] == name or module.endswith("." + name):
            return name
    return "none"


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform == "darwin"


def _panda(model):
    from .model import PandaModel, load_panda
    from .sim import PandaSim

    if isinstance(model, PandaSim):
        return model.panda
    if isinstance(model, PandaModel):
        return model
    return load_panda(model)


def _scene_arrays(traj: dict, panda, fps: float, seconds: float | None, t_range):
    """The per-frame rows of the trajectory and the ids the renderer needs (plain arrays only,
    so that a child process can render from an .npz and an .mjb)."""
    t = np.asarray(traj["t"], float)
    dt = float(traj.get("dt", t[1] - t[0] if len(t) > 1 else 1e-3))
    t0, t1 = (t[0], t[-1] + dt) if t_range is None else (float(t_range[0]), float(t_range[1]))
    duration = max(t1 - t0, dt)
    seconds = min(duration, 8.0) if seconds is None else float(seconds)
    n_frames = max(1, int(round(seconds * fps)))
    speed = duration / seconds
    times = t0 + np.arange(n_frames) * speed / fps
    ticks = np.clip(np.round((times - t[0]) / dt).astype(int), 0, len(t) - 1)
    N = len(t)

    def rows(key: str, default: Any) -> np.ndarray:
        a = traj.get(key)
        if a is None:
            a = np.broadcast_to(np.asarray(default), (N,) + np.shape(default))
        return np.asarray(a)[ticks]

    n = panda.n_joints
    return {
        "q": rows("q", np.zeros(n)).astype(float),
        "reference": rows("reference", np.full(n, np.nan)).astype(float),
        "force": rows("force", np.zeros(6)).astype(float),
        "force_body": rows("force_body", -1).astype(int),
        "hold_active": rows("hold_active", np.zeros(n, bool)).astype(bool),
        "obstacle_enabled": rows("obstacle_enabled", False).astype(bool),
        "obstacle_pos": rows("obstacle_pos", np.zeros(3)).astype(float),
        "obstacle_size": rows("obstacle_size", np.full(3, 0.05)).astype(float),
        "times": times,
        "qpos_adr": np.asarray(panda.qpos_adr),
        "ids": np.array(
            [panda.obstacle_geom, panda.obstacle_mocap, panda.obstacle_body, int(panda.body_ids[3])]
        ),
        "speed": np.array(speed),
        "phase": _phases(
            rows("force", np.zeros(6)),
            rows("hold_active", np.zeros(n, bool)),
            rows("obstacle_enabled", False),
        ),
    }


#: Caption codes of :func:`_phases`, in the order of their numbers.
PHASES = ("", "push", "pull", "hold", "obstacle")


def _phases(force: np.ndarray, hold_active: np.ndarray, obstacle: np.ndarray) -> np.ndarray:
    """Per frame, the index in :data:`PHASES` of what is happening: the first force of the run is
    a push and the opposite one a pull; a hold wins over both; an obstacle in place shows too."""
    f = np.asarray(force, float)[:, :3]
    acting = np.linalg.norm(f, axis=1) > 1e-9
    first = f[np.argmax(acting)] if acting.any() else np.zeros(3)
    along = f @ first
    phase = np.zeros(len(f), int)
    phase[acting & (along > 0)] = 1
    phase[acting & (along < 0)] = 2
    phase[np.asarray(obstacle, bool)] = 4
    phase[np.asarray(hold_active, bool).reshape(len(f), -1).any(axis=1)] = 3
    return phase


def render_frames(
    model: mujoco.MjModel,
    arrays: dict,
    width: int = 400,
    height: int = 300,
    camera: str | int | None = None,
    show_reference: bool = True,
    fast: bool = True,
) -> list[np.ndarray]:
    """RGB frames [height, width, 3] for the rows of :func:`_scene_arrays` (no file I/O)."""
    m = copy.copy(model)  # the frames change geom sizes and colours: never on the caller's model
    m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
    m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
    scene = _Scene(m, arrays)
    cam = _camera(m, camera)
    renderer = mujoco.Renderer(m, height=height, width=width)
    frames = []
    try:
        for i in range(len(arrays["times"])):
            scene.pose(i)
            renderer.update_scene(scene.data, camera=cam, scene_option=scene.option)
            scn = renderer.scene
            if fast:  # shadows and reflections cost ~5x per frame with software GL (llvmpipe)
                scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
                scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            scene.decorate(scn, i, show_reference)
            frames.append(_caption(renderer.render().copy(), arrays, i))
    finally:
        renderer.close()
    return frames


def _caption(frame: np.ndarray, arrays: dict, i: int) -> np.ndarray:
    """The simulated time and the phase (push, pull, hold, obstacle) in the frame's top-left corner."""
    from PIL import Image, ImageDraw

    text = f"t = {float(arrays['times'][i]):5.2f} s"
    phase = PHASES[int(arrays["phase"][i])] if "phase" in arrays else ""
    if phase:
        text += f"   {phase}"
    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    draw.rectangle((0, 0, 8 + 7 * len(text), 18), fill=(0, 0, 0))
    draw.text((4, 3), text, fill=(255, 255, 255))
    return np.asarray(image)


def _camera(m: mujoco.MjModel, camera: str | int | None) -> str | int | mujoco.MjvCamera:
    """A camera of the model as given, or :data:`DEFAULT_VIEW` for None (or "default")."""
    if isinstance(camera, str) and mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        raise ValueError(f"the model has no camera named {camera!r}; use camera=None for the default view")
    if camera is not None and not (isinstance(camera, str) and camera == "default"):
        return camera
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(m, cam)
    cam.lookat[:] = DEFAULT_VIEW["lookat"]
    cam.distance, cam.azimuth, cam.elevation = (DEFAULT_VIEW[k] for k in ("distance", "azimuth", "elevation"))
    return cam


class _Scene:
    """One frame's world: the arm at row i's pose with the obstacle as recorded (:meth:`pose`),
    then the ghost of the reference, the force arrow and the hold ball added to the rendered
    scene (:meth:`decorate`)."""

    def __init__(self, m: mujoco.MjModel, arrays: dict):
        self.m, self.arrays = m, arrays
        self.data = mujoco.MjData(m)
        self.ghost = mujoco.MjData(m)
        self.obstacle_geom, self.mocap, _, self.elbow = (int(i) for i in arrays["ids"])
        self.qadr = arrays["qpos_adr"]
        self.option = mujoco.MjvOption()
        self.perturb = mujoco.MjvPerturb()

    def pose(self, i: int) -> None:
        a, m, d, g = self.arrays, self.m, self.data, self.obstacle_geom
        d.qpos[self.qadr] = a["q"][i]
        d.mocap_pos[self.mocap] = a["obstacle_pos"][i]
        m.geom_size[g] = a["obstacle_size"][i]
        m.geom_rgba[g, 3] = 1.0 if a["obstacle_enabled"][i] else 0.0
        mujoco.mj_forward(m, d)

    def decorate(self, scn: mujoco.MjvScene, i: int, show_reference: bool) -> None:
        a = self.arrays
        ref = a["reference"][i]
        if show_reference and np.all(np.isfinite(ref)):
            self._add_ghost(scn, ref)
        f = a["force"][i, :3]
        body = int(a["force_body"][i])
        if body >= 0 and np.linalg.norm(f) > 1e-9 and scn.ngeom < scn.maxgeom:
            self._add_force_arrow(scn, f, body)
        if a["hold_active"][i].any() and scn.ngeom < scn.maxgeom:
            self._add_hold_ball(scn)

    def _add_ghost(self, scn: mujoco.MjvScene, ref: np.ndarray) -> None:
        """The arm at the reference pose, translucent blue."""
        m, ghost = self.m, self.ghost
        ghost.qpos[:] = self.data.qpos
        ghost.qpos[self.qadr] = ref
        mujoco.mj_kinematics(m, ghost)
        start = scn.ngeom
        mujoco.mjv_addGeoms(m, ghost, self.option, self.perturb, mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
        for k in range(start, scn.ngeom):
            scn.geoms[k].rgba[:3] = (0.35, 0.6, 1.0)
            scn.geoms[k].rgba[3] = GHOST_ALPHA

    def _add_force_arrow(self, scn: mujoco.MjvScene, f: np.ndarray, body: int) -> None:
        """An arrow along the force ``f`` [N], :data:`METRES_PER_NEWTON` long per N, ending at ``body``."""
        direction = f / np.linalg.norm(f)
        tip = self.data.xipos[body] - 0.07 * direction  # stop at the link's surface, not inside it
        tail = tip - f * METRES_PER_NEWTON
        geom = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(
            geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(), ARROW_RGBA
        )
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.02, tail, tip)
        scn.ngeom += 1

    def _add_hold_ball(self, scn: mujoco.MjvScene) -> None:
        """A green ball on the elbow: someone holds the arm."""
        geom = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(
            geom,
            mujoco.mjtGeom.mjGEOM_SPHERE,
            np.full(3, 0.08),
            self.data.xpos[self.elbow].copy(),
            np.eye(3).ravel(),
            HOLD_RGBA,
        )
        scn.ngeom += 1


#: Video formats by file suffix, and what writes them.
VIDEO_FORMATS = {".gif": "Pillow", ".mp4": "imageio-ffmpeg, which ships its own ffmpeg"}


def check_video_path(path: str | os.PathLike) -> Path:
    """The video path, checked before a run: a known format and a folder that can be written.

    Raises ValueError naming the path and the formats there are; MP4 also needs the [video]
    extra (imageio-ffmpeg), checked here, not after the run."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_FORMATS:
        known = ", ".join(f"{s} ({w})" for s, w in VIDEO_FORMATS.items())
        raise ValueError(
            f"cannot write a video to {path}: unknown video format {suffix or '(none)'}; use {known}"
        )
    if suffix == ".mp4":
        _ffmpeg_exe()
    folder = path.parent if str(path.parent) else Path(".")
    if folder.exists() and not os.access(folder, os.W_OK):
        raise ValueError(f"cannot write a video to {path}: the folder {folder} is not writable")
    return path


def _ffmpeg_exe() -> str:
    """imageio-ffmpeg's bundled ffmpeg (no system ffmpeg needed), else one on PATH."""
    try:
        import imageio_ffmpeg
    except ImportError:
        found = shutil.which("ffmpeg")
        if found is None:
            raise ValueError(
                "MP4 needs imageio-ffmpeg (pip install 'factorgraph-ai[video]') or an ffmpeg on PATH; "
                "or write a .gif"
            ) from None
        return found
    return imageio_ffmpeg.get_ffmpeg_exe()


def write_video(frames: list[np.ndarray], path: str | os.PathLike, fps: float = 30) -> Path:
    """Write RGB frames [height, width, 3] to ``path`` (.gif, or .mp4 with ffmpeg), atomically:
    the writer :func:`render_video` uses, for frames drawn another way (the 2-DOF arm's)."""
    return _write(list(frames), Path(path), fps)


def _write(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    suffix = check_video_path(path).suffix.lower()
    with atomic_path(path) as tmp:
        (_write_gif if suffix == ".gif" else _write_mp4)(frames, tmp, fps)
    return path


def _write_gif(frames: list[np.ndarray], path: Path, fps: float) -> None:
    from PIL import Image

    # one palette for the whole clip (from a sample of frames): ~20x faster than a palette per
    # frame and a quarter of the size, with no flicker between frames
    sample = np.concatenate(frames[:: max(1, len(frames) // 8)], axis=0)
    palette = Image.fromarray(sample).quantize(
        colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    durations = gif_frame_durations(len(images), fps)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)


def gif_frame_durations(n_frames: int, fps: float) -> list[int]:
    """Per-frame durations in ms for a GIF of ``n_frames`` at ``fps``.

    GIF stores delays in whole centiseconds, so 30 fps cannot be one delay (33.3 ms is written as
    30 ms: a 3 s clip plays in 2.7 s). Rounding the cumulative time instead (30, 40, 30, 30, 40, ...
    ms) keeps every frame within 10 ms of its due time and the clip exactly ``n_frames / fps`` long.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number of frames per second, got {fps!r}")
    due_cs = np.round(np.arange(n_frames + 1) * 100.0 / fps).astype(int)
    return [10 * max(1, int(d)) for d in np.diff(due_cs)]


def _write_mp4(frames: list[np.ndarray], path: Path, fps: float) -> None:
    h, w = frames[0].shape[:2]
    raw_input = ["-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", str(fps), "-i", "-"]
    # yuv420p (what players expect) needs even sizes: pad by one pixel where odd
    output = ["-pix_fmt", "yuv420p", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-f", "mp4", str(path)]
    cmd = [_ffmpeg_exe(), "-y", "-loglevel", "error", *raw_input, *output]
    done = subprocess.run(cmd, input=b"".join(f.tobytes() for f in frames), capture_output=True)
    if done.returncode != 0:
        raise OSError(f"ffmpeg could not write {path}: {done.stderr.decode(errors='replace').strip()}")


def render_video(
    trajectory: dict,
    model: Any = "builtin",
    path: str | os.PathLike = "panda.gif",
    fps: float = 30,
    seconds: float | None = None,
    *,
    width: int = 400,
    height: int = 300,
    camera: str | int | None = None,
    t_range: tuple[float, float] | None = None,
    show_reference: bool = True,
    fast: bool = True,
) -> Path:
    """Write a video of ``trajectory`` to ``path`` (.gif, or .mp4 with ffmpeg) and return the path.

    ``model``: the PandaModel (or PandaSim, or a :func:`~factorgraph_ai.sims.panda.load_panda`
    source) the trajectory was run with. ``seconds``: the video's length; the trajectory time
    span (all of it, or ``t_range`` = (start, end) in s) is played back at
    ``span / seconds`` times real time. Default: real time for runs up to 8 s, else squeezed
    into 8 s. ``camera``: None for the default view, or a camera name/id of the model (the
    built-in model has "overview").
    """
    panda = _panda(model)
    arrays = _scene_arrays(trajectory, panda, fps, seconds, t_range)
    frames = _render_anywhere(panda.model, arrays, width, height, camera, show_reference, fast)
    return _write(frames, Path(path), fps)


def _render_anywhere(
    model: mujoco.MjModel,
    arrays: dict,
    width: int,
    height: int,
    camera: str | int | None,
    show_reference: bool,
    fast: bool,
) -> list[np.ndarray]:
    """The frames, rendered in this process if its GL backend can, else in a child process with
    each of :data:`FALLBACK_BACKENDS`; the error names every attempt when none works."""
    backend = gl_backend()
    try:
        if backend == "none" or (backend == "glfw" and not _has_display()):
            # GLFW without a display can abort the whole process instead of raising: do not try it
            raise RuntimeError(
                f"MuJoCo was imported with the {backend!r} GL backend and there is no display "
                "(set MUJOCO_GL=egl before importing mujoco to render in this process)"
            )
        return render_frames(model, arrays, width, height, camera, show_reference, fast)
    except Exception as exc:  # noqa: BLE001 - no usable GL context in this process: try the others
        failures = [f"MUJOCO_GL={backend} in this process: {exc}"]
        for other in (b for b in FALLBACK_BACKENDS if b != backend):
            try:
                return _render_in_child(other, model, arrays, width, height, camera, show_reference, fast)
            except Exception as child_exc:  # noqa: BLE001
                failures.append(f"MUJOCO_GL={other} in a child process: {child_exc}")
        raise RuntimeError("no OpenGL backend works for offscreen rendering; " + "; ".join(failures)) from exc


def _render_in_child(backend, model, arrays, width, height, camera, show_reference, fast) -> list[np.ndarray]:
    with tempfile.TemporaryDirectory() as tmp:
        mjb, npz, out = Path(tmp) / "model.mjb", Path(tmp) / "scene.npz", Path(tmp) / "frames.npy"
        mujoco.mj_saveModel(model, str(mjb), None)
        np.savez(npz, **arrays)
        env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
        cmd = [
            sys.executable,
            "-m",
            "factorgraph_ai.sims.panda.video",
            str(mjb),
            str(npz),
            str(out),
            str(width),
            str(height),
            str(camera),
            "1" if show_reference else "0",
            "1" if fast else "0",
        ]
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
        if res.returncode != 0:
            raise RuntimeError(
                res.stderr.strip().splitlines()[-1] if res.stderr.strip() else f"exit {res.returncode}"
            )
        return list(np.load(out))


def _child_main(argv) -> int:
    mjb, npz, out, width, height, camera, show, fast = argv
    model = mujoco.MjModel.from_binary_path(mjb)
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    cam = None if camera == "None" else int(camera) if camera.lstrip("-").isdigit() else camera
    frames = render_frames(model, arrays, int(width), int(height), cam, show == "1", fast == "1")
    np.save(out, np.stack(frames))
    return 0


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
