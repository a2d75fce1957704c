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
import threading
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from factorgraph_ai import kernels

__all__ = ["available", "run_ticks", "CHUNK"]

#: ticks per mj_step call: Ctrl-C is handled between chunks (about 5 ms of a Panda run)
CHUNK = 1000
#: runs that can be in progress at once (threads); more fall back to the Python loop
SLOTS = 64

# the header: one int64 row per run, read and written by the callback
_FIELDS = (
    "k", "ticks", "turn", "status", "nsub", "sub", "n", "mu", "mu_p", "u", "fe", "monitor",
    "nq", "nv", "nu", "width", "nints", "nfloats",
    "qpos", "qvel", "ctrl", "qadr", "dadr", "aadr", "S", "Y", "noise", "goal", "gv",
    "U", "MU", "MUP", "FE", "SPE", "buffers", "ints", "floats",
)  # fmt: skip
H = {name: i for i, name in enumerate(_FIELDS)}
HEADER = len(_FIELDS)

_lock = threading.Lock()
_registry = np.zeros((SLOTS, 2), dtype=np.int64)  # (MjData address, header address); 0: free
_state: dict[str, Any] = {"callback": None, "pointer": None, "active": 0, "failed": False}


def _intrinsics() -> tuple[Callable, Callable, Callable]:
    """Addresses as integers and back (numba has no cast for them)."""
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def address_of(typingctx, ptr):  # type: ignore[no-untyped-def]
        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            return builder.ptrtoint(args[0], ir.IntType(64))

        return types.int64(ptr), codegen

    def pointer_to(kind: Any) -> Callable:
        @intrinsic
        def to_pointer(typingctx, address):  # type: ignore[no-untyped-def]
            def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
                return builder.inttoptr(args[0], context.get_value_type(types.CPointer(kind)))

            return types.CPointer(kind)(types.int64), codegen

        return to_pointer

    return address_of, pointer_to(types.float64), pointer_to(types.int64)


def _tick_source(address_of: Callable, doubles: Callable, longs: Callable, tick: Callable) -> Callable:
    """The callback's work for one run (its header ``h``), as a function for numba to compile."""
    from numba import carray

    K, TICKS, TURN, STATUS, NSUB, SUB, N_, MU_, MUP_, U_, FE_, MON = (H[f] for f in _FIELDS[:12])

    A_FE, A_MU, A_MUP, A_S, A_SPE, A_U, A_Y, A_aadr, A_buffers, A_ctrl, A_dadr, A_floats, A_goal, A_gv, A_ints, A_nfloats, A_nints, A_noise, A_nq, A_nu, A_nv, A_qadr, A_qpos, A_qvel, A_width = (H["FE"], H["MU"], H["MUP"], H["S"], H["SPE"], H["U"], H["Y"], H["aadr"], H["buffers"], H["ctrl"], H["dadr"], H["floats"], H["goal"], H["gv"], H["ints"], H["nfloats"], H["nints"], H["noise"], H["nq"], H["nu"], H["nv"], H["qadr"], H["qpos"], H["qvel"], H["width"])

    def control_tick(h):  # type: ignore[no-untyped-def]
        if h[STATUS] != 0:
            return
        sub = h[SUB]
        h[SUB] = 0 if sub + 1 >= h[NSUB] else sub + 1
        k, N, n = h[K], h[TICKS], h[N_]
        if sub != 0 or k >= N:
            return  # a physics substep within a tick: ctrl holds
        qpos, qvel = carray(doubles(h[A_qpos]), h[A_nq]), carray(doubles(h[A_qvel]), h[A_nv])
        ctrl = carray(doubles(h[A_ctrl]), h[A_nu])
        qadr, dadr = carray(longs(h[A_qadr]), n), carray(longs(h[A_dadr]), n)
        S, Y = carray(doubles(h[A_S]), (N, 2, n)), carray(doubles(h[A_Y]), (N, 2, n))
        noise = carray(doubles(h[A_noise]), (N, 2, n))
        for j in range(n):
            S[k, 0, j], S[k, 1, j] = qpos[qadr[j]], qvel[dadr[j]]
            Y[k, 0, j], Y[k, 1, j] = S[k, 0, j] + noise[k, 0, j], S[k, 1, j] + noise[k, 1, j]
        buffers = carray(doubles(h[A_buffers]), (3, h[A_width]))
        turn = h[TURN]
        MU, MUP = carray(doubles(h[A_MU]), (N, n)), carray(doubles(h[A_MUP]), (N, n))
        for j in range(n):  # the belief held when the sensors are read, before this tick's update
            MU[k, j], MUP[k, j] = buffers[turn, h[MU_] + j], buffers[turn, h[MUP_] + j]
        goal = carray(doubles(h[A_goal]), (N, n))
        gv = carray(doubles(h[A_gv]), (N, n)) if h[A_gv] != 0 else goal
        ints, floats = carray(longs(h[A_ints]), h[A_nints]), carray(doubles(h[A_floats]), h[A_nfloats])
        if not tick(buffers, turn, Y[k, 0], Y[k, 1], goal[k], gv[k], ints, floats):
            h[STATUS] = 1  # nothing committed; the caller raises the controller's error
            return
        turn = (turn + 1) % 3
        h[TURN] = turn
        U, aadr = carray(doubles(h[A_U]), (N, n)), carray(longs(h[A_aadr]), n)
        for j in range(n):
            U[k, j] = buffers[turn, h[U_] + j]
            ctrl[aadr[j]] = U[k, j]  # MuJoCo clamps it to ctrlrange, as the Python loop relies on
        if h[MON] != 0:
            carray(doubles(h[A_FE]), N)[k] = buffers[turn, h[FE_]]
            carray(doubles(h[A_SPE]), N)[k] = buffers[turn, h[FE_] + 1]
        h[K] = k + 1

    return control_tick


def _build(tick: Callable) -> Any:
    """Compile the callback (once per process: the registry's address is built into it)."""
    import numba
    from numba import carray, types

    address_of, doubles, longs = _intrinsics()
    control_tick = numba.njit(nogil=True)(_tick_source(address_of, doubles, longs, tick))
    registry, slots = int(_registry.ctypes.data), SLOTS

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nogil=True)
    def control(m, d):  # type: ignore[no-untyped-def]
        key = address_of(d)
        rows = carray(longs(registry), (slots, 2))
        for s in range(slots):
            if rows[s, 0] == key:
                control_tick(carray(longs(rows[s, 1]), HEADER))
                return

    return control


def available(model: mujoco.MjModel) -> bool:
    """Whether runs of ``model`` can go through the callback: numba on, one control call per
    step (not RK4, which calls it at every stage), and no foreign control callback installed."""
    if kernels.jit() is None or _state["failed"]:
        return False
    if int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
        return False
    installed = mujoco.get_mjcb_control()
    return installed is None or installed is _state["pointer"]


def _callback(program: Any) -> Any:
    """The installed callback's ctypes pointer, compiled on first use."""
    if _state["callback"] is None:
        cfunc = _build(program.kernel)
        _state["callback"] = cfunc
        _state["pointer"] = ctypes.cast(cfunc.address, ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p))
    return _state["pointer"]


def _address(a: np.ndarray) -> int:
    return int(a.ctypes.data)


def _header(data: mujoco.MjData, program: Any, plant: dict, tape: Any, inputs: dict, monitor: bool) -> tuple:
    """The run's header and the arrays it points to (kept alive by the caller)."""
    keep = {
        "qadr": np.ascontiguousarray(plant["qadr"], dtype=np.int64),
        "dadr": np.ascontiguousarray(plant["dadr"], dtype=np.int64),
        "aadr": np.ascontiguousarray(plant["aadr"], dtype=np.int64),
        "noise": np.ascontiguousarray(inputs["noise"], dtype=float),
        "goal": np.ascontiguousarray(inputs["goal"], dtype=float),
    }
    gv = inputs.get("goal_velocity")
    keep["gv"] = None if gv is None or not program.velocity else np.ascontiguousarray(gv, dtype=float)
    h = np.zeros(HEADER, dtype=np.int64)
    values = {
        "ticks": len(keep["goal"]), "turn": program.turn, "nsub": plant["nsub"], "n": program.n,
        "mu": program.mu, "mu_p": program.mu_p, "u": program.u, "fe": program.fe, "monitor": int(monitor),
        "nq": data.qpos.size, "nv": data.qvel.size, "nu": data.ctrl.size,
        "width": program.buffers.shape[-1], "nints": program.ints.size, "nfloats": program.floats.size,
        "qpos": _address(data.qpos), "qvel": _address(data.qvel), "ctrl": _address(data.ctrl),
        "S": _address(tape.S), "Y": _address(tape.Y), "U": _address(tape.U), "MU": _address(tape.MU),
        "MUP": _address(tape.MUP), "FE": _address(tape.FE), "SPE": _address(tape.SPE),
        "buffers": _address(program.buffers), "ints": _address(program.ints),
        "floats": _address(program.floats),
    }  # fmt: skip
    for name in ("qadr", "dadr", "aadr", "noise", "goal"):
        values[name] = _address(keep[name])
    values["gv"] = 0 if keep["gv"] is None else _address(keep["gv"])
    for name, value in values.items():
        h[H[name]] = value
    return h, keep


def _register(data: mujoco.MjData, header: np.ndarray, program: Any) -> int | None:
    """A free registry row for this run (the callback installed with the first), or None."""
    with _lock:
        pointer = _callback(program)
        free = np.flatnonzero(_registry[:, 0] == 0)
        if not free.size:
            return None
        slot = int(free[0])
        _registry[slot, 1] = _address(header)
        _registry[slot, 0] = int(data._address)  # the key last: the row is complete when seen
        if _state["active"] == 0:
            mujoco.set_mjcb_control(pointer)
        _state["active"] += 1
        return slot


def _unregister(slot: int) -> None:
    with _lock:
        _registry[slot, 0] = 0
        _registry[slot, 1] = 0
        _state["active"] -= 1
        if _state["active"] == 0:
            mujoco.set_mjcb_control(None)


def run_ticks(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    program: Any,
    plant: dict,
    tape: Any,
    inputs: dict,
    monitor: bool = True,
) -> int | None:
    """Run ``len(inputs["goal"])`` ticks through the callback, recording into ``tape`` (S, Y
    [N, 2, n]; U, MU, MUP [N, n]; FE, SPE [N]); ``plant``: qadr, dadr, aadr [n] and nsub;
    ``inputs``: noise [N, 2, n], goal and goal_velocity (or None) [N, n]. Returns None when all
    ran, the index of a tick that failed its finiteness check (nothing of it committed), or -1
    when no registry row was free (nothing ran: use the Python loop)."""
    header, keep = _header(data, program, plant, tape, inputs, monitor)
    slot = _register(data, header, program)
    if slot is None:
        return -1
    N, nsub = int(header[H["ticks"]]), int(plant["nsub"])
    try:
        while header[H["k"]] < N and header[H["status"]] == 0:
            mujoco.mj_step(model, data, min(CHUNK, N - int(header[H["k"]])) * nsub)
    finally:
        _unregister(slot)
        program.advance(int(header[H["k"]]))
        del keep
    return None if header[H["status"]] == 0 else int(header[H["k"]])
