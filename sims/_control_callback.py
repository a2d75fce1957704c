"""The closed loop inside MuJoCo: the controller's compiled tick as MuJoCo's control callback.

MuJoCo calls ``mjcb_control`` once per ``mj_step``, after the position and velocity stages
and before the actuation: the moment at which the Python loop would have read the state and
set ``ctrl``. A numba ``cfunc`` installed there reads (q, q'), adds the tick's sensor noise,
records the state, the readings and the belief held, runs the controller's fused tick (the
very kernel its ``step()`` calls: :class:`~factorgraph_ai.models.TickProgram`), writes the
command into ``ctrl`` and records it with F and the SPE. One ``mj_step(m, d, nstep)`` then
runs many ticks with no Python between them and without the GIL (MuJoCo releases it), so a
run goes at the physics' own speed and runs on threads use every core.

The callback is one for the whole process; it finds a run by its ``MjData`` address in a
small registry (one row per run in progress: threads each register their own), and does
nothing for any other ``MjData``, so a Python loop stepping at the same time is unaffected.
It is installed while at least one run is registered and removed after the last, and never
over a callback someone else installed (the loop then keeps its Python path).

Between chunks of ticks the loop returns to Python, so Ctrl-C stops a run within a chunk
(the callback itself runs no Python and swallows nothing). A tick whose inputs or results
are not finite commits nothing and stops the run (``status``); the caller re-runs that tick
through ``controller.step`` to raise the controller's own error.
"""

from __future__ import annotations

import ctypes
import os
import threading
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from factorgraph_ai import kernels

__all__ = ["available", "run_ticks", "CHUNK"]

#: ticks per mj_step call: Ctrl-C is handled between chunks (about 5 ms of a Panda run); the
#: one loop's period, so that its periodic checks fall between chunks at the same ticks
CHUNK = 1024
#: runs that can be in progress at once (threads); more fall back to the Python loop
SLOTS = 64

_lock = threading.Lock()
#: numba on (decided at import, as every kernel's compile is; kernels.jit() builds a decorator
#: per call, a tenth of a millisecond of each run's set-up)
_COMPILED = kernels.jit() is not None
_registry = np.zeros((SLOTS, 2), dtype=np.int64)  # (MjData address, header address); 0: free
_state: dict[str, Any] = {"callback": None, "pointer": None, "active": 0}


def _new_lock_in_child() -> None:
    """A forked worker (sims/batch.py) starts with a free lock, whatever a thread held at the fork."""
    global _lock
    _lock = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_new_lock_in_child)


def available(model: mujoco.MjModel) -> bool:
    """Whether runs of ``model`` can go through the callback: numba on, one control call per
    step (not RK4, which calls it at every stage), and no foreign control callback installed."""
    if not _COMPILED:
        return False
    if int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
        return False
    installed = mujoco.get_mjcb_control()
    return installed is None or installed is _state["pointer"]


def _callback() -> Any:
    """The installed callback's ctypes pointer, compiled on first use."""
    if _state["callback"] is None:
        from . import _callback_kernel

        cfunc = _callback_kernel.build_callback(int(_registry.ctypes.data), SLOTS)
        _state["callback"] = cfunc
        _state["pointer"] = ctypes.cast(
            cfunc.address, ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
        )
    return _state["pointer"]


def _address(a: np.ndarray) -> int:
    return int(a.ctypes.data)


def _contiguous(*arrays: np.ndarray | None) -> bool:
    """Whether the callback can write these arrays by address (C-contiguous float64)."""
    return all(
        a is None or (a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable) for a in arrays
    )


def _header(
    port: Any, program: Any, tape: Any, goal: np.ndarray, goal_v: np.ndarray | None, u0: np.ndarray | None
) -> tuple:
    """The run's header and the arrays it points to (kept alive by the caller)."""
    from ._callback_kernel import FIELDS, HEADER

    qadr, dadr, aadr = (np.ascontiguousarray(a, dtype=np.int64) for a in port.addresses)
    keep = {"qadr": qadr, "dadr": dadr, "aadr": aadr, "goal": np.ascontiguousarray(goal, dtype=float)}
    keep["u0"] = np.zeros(program.n) if u0 is None else np.ascontiguousarray(u0, dtype=float).reshape(-1)
    data, monitor = port.data, tape.free_energy is not None
    values = {
        "ticks": len(goal), "turn": program.turn, "nsub": port.substeps, "n": program.n,
        "mu": program.mu, "mu_p": program.mu_p, "u": program.u, "fe": program.fe, "monitor": int(monitor),
        "nq": data.qpos.size, "nv": data.qvel.size, "nu": data.ctrl.size,
        "width": program.buffers.shape[-1], "nints": program.ints.size, "nfloats": program.floats.size,
        "qpos": _address(data.qpos), "qvel": _address(data.qvel), "ctrl": _address(data.ctrl),
        "S": _address(tape.state), "Y": _address(tape.reading), "noise": _address(tape.noise),
        "U": _address(tape.u), "MU": _address(tape.mu), "MUP": _address(tape.mu_p),
        "FE": _address(tape.free_energy) if monitor else 0, "SPE": _address(tape.spe) if monitor else 0,
        "buffers": _address(program.buffers), "ints": _address(program.ints),
        "floats": _address(program.floats), "gv": 0, "delay": int(u0 is not None),
        "carry_from": program.carry[0], "carry_to": program.carry[1], "carry_n": program.carry[2],
    }  # fmt: skip
    if program.velocity:  # no goal velocity given: zeros, as the controller's step writes for None
        given = np.zeros_like(keep["goal"]) if goal_v is None else goal_v
        keep["gv"] = np.ascontiguousarray(given, dtype=float)
        values["gv"] = _address(keep["gv"])
    for name in ("qadr", "dadr", "aadr", "goal", "u0"):
        values[name] = _address(keep[name])
    h = np.zeros(HEADER, dtype=np.int64)
    at = {name: i for i, name in enumerate(FIELDS)}
    for name, value in values.items():
        h[at[name]] = value
    return h, keep


def _register(data: mujoco.MjData, header: np.ndarray) -> int | None:
    """A free registry row for this run (the callback installed with the first), or None."""
    with _lock:
        pointer = _callback()
        free = np.flatnonzero(_registry[:, 0] == 0)
        if not free.size:
            return None
        slot = int(free[0])
        _state["active"] += 1
        if _state["active"] == 1:
            mujoco.set_mjcb_control(pointer)
        _registry[slot, 1] = _address(header)
        _registry[slot, 0] = int(data._address)  # the key last: the row is complete when seen
        return slot


def _unregister(slot: int) -> None:
    with _lock:
        _registry[slot, 0] = 0
        _registry[slot, 1] = 0
        _state["active"] -= 1
        if _state["active"] == 0:
            mujoco.set_mjcb_control(None)


def run_ticks(
    port: Any,
    program: Any,
    tape: Any,
    goal: np.ndarray,
    goal_velocity: np.ndarray | None,
    between: Callable[[int], object] | None = None,
    u0: np.ndarray | None = None,
) -> int | None:
    """Run ``len(goal)`` ticks through the callback.

    ``port``: the plant's ``model``, ``data``, ``addresses`` (the joints' qpos, dof and actuator
    indices [n] each) and ``substeps`` per tick; ``program``: the controller's
    :class:`~factorgraph_ai.models.TickProgram`; ``tape``: the recording, ``state`` and
    ``reading`` [2, N, n], ``mu``, ``mu_p``, ``u`` [N, n], ``free_energy`` and ``spe`` [N] (or
    None: not read) and the drawn ``noise`` [N, 2, n]; ``goal``, ``goal_velocity`` (or None)
    [N, n]. ``between(k)`` is called after each chunk with the ticks done so far. ``u0`` [n]:
    the one-tick actuation delay (each tick applies the previous tick's command, ``u0`` first);
    None: each tick applies its own.

    Returns None when all ran, the index of a tick that failed its finiteness check (nothing
    of it committed; the caller raises), or -1 when nothing ran (no free registry row, or a
    tape the callback cannot write by address): use the Python loop."""
    from ._callback_kernel import STATUS, K

    arrays = (tape.state, tape.reading, tape.noise, tape.u, tape.mu, tape.mu_p, tape.free_energy, tape.spe)
    if not _contiguous(*arrays):
        return -1
    header, keep = _header(port, program, tape, goal, goal_velocity, u0)
    N, nsub, slot = len(goal), int(port.substeps), None
    try:
        slot = _register(port.data, header)
        if slot is None:
            return -1
        while header[K] < N and header[STATUS] == 0:
            mujoco.mj_step(port.model, port.data, min(CHUNK, N - int(header[K])) * nsub)
            if between is not None and header[STATUS] == 0:
                between(int(header[K]))
    finally:
        if slot is not None:
            _unregister(slot)
        program.advance(int(header[K]))
        del keep
    return None if header[STATUS] == 0 else int(header[K])


def prepare() -> None:
    """Compile the callback now (before forking workers, so that they inherit it), if it can run."""
    if _COMPILED:
        with _lock:
            _callback()
