"""The compiled half of sims/_control_callback.py (imported only when numba is): the run's
header layout, the work of one tick (cached by numba like every kernel) and the ``cfunc``
MuJoCo calls (compiled once per process: the registry's address is built into it)."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import carray, types
from numba.extending import intrinsic

from factorgraph_ai.models import TICK_KERNEL

#: the header's fields, one int64 each: the run's position and layout, then the addresses of
#: MuJoCo's qpos, qvel, ctrl, of the index arrays, the recording, the inputs and the tick
FIELDS = (
    "k", "ticks", "turn", "status", "nsub", "sub", "n", "mu", "mu_p", "u", "fe", "monitor",
    "nq", "nv", "nu", "width", "nints", "nfloats",
    "qpos", "qvel", "ctrl", "qadr", "dadr", "aadr", "S", "Y", "noise", "goal", "gv",
    "U", "MU", "MUP", "FE", "SPE", "buffers", "ints", "floats", "delay", "u0",
    "carry_from", "carry_to", "carry_n",
)  # fmt: skip
HEADER = len(FIELDS)
(
    K, TICKS, TURN, STATUS, NSUB, SUB, N_JOINTS, MU, MU_P, U_AT, FE_AT, MONITOR,
    NQ, NV, NU, WIDTH, NINTS, NFLOATS,
    QPOS, QVEL, CTRL, QADR, DADR, AADR, REC_S, REC_Y, NOISE, GOAL, GOAL_V,
    REC_U, REC_MU, REC_MUP, REC_FE, REC_SPE, BUFFERS, INTS, FLOATS, DELAY, U0,
    CARRY_FROM, CARRY_TO, CARRY_N,
) = range(HEADER)  # fmt: skip


@intrinsic
def _address_of(typingctx, ptr):  # type: ignore[no-untyped-def]
    """A pointer as an integer."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.ptrtoint(args[0], ir.IntType(64))

    return types.int64(ptr), codegen


def _pointer_to(kind: Any) -> Any:
    @intrinsic
    def to_pointer(typingctx, address):  # type: ignore[no-untyped-def]
        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            return builder.inttoptr(args[0], context.get_value_type(types.CPointer(kind)))

        return types.CPointer(kind)(types.int64), codegen

    return to_pointer


_doubles = _pointer_to(types.float64)  # an integer address as a float64 pointer
_longs = _pointer_to(types.int64)


@numba.njit(cache=True, nogil=True)
def _at(i: int) -> int:
    """An index read as unsigned: numba then skips the wrap-around of negative indices (a
    compare and select per access; the indices here are never negative)."""
    return np.uint64(i)  # type: ignore[return-value]


@numba.njit(cache=True, nogil=True)
def _read_state(h: Any, k: int, n: int, N: int) -> None:
    """(q, q') into the recording, and the readings y = (q, q') + this tick's noise."""
    qpos, qvel = carray(_doubles(h[QPOS]), h[NQ]), carray(_doubles(h[QVEL]), h[NV])
    qadr, dadr = carray(_longs(h[QADR]), n), carray(_longs(h[DADR]), n)
    S, Y = carray(_doubles(h[REC_S]), (2, N, n)), carray(_doubles(h[REC_Y]), (2, N, n))
    noise = carray(_doubles(h[NOISE]), (N, 2, n))
    k = _at(k)
    for i in range(n):
        j = _at(i)
        q, dq = qpos[_at(qadr[j])], qvel[_at(dadr[j])]
        S[0, k, j], S[1, k, j] = q, dq
        Y[0, k, j], Y[1, k, j] = q + noise[k, 0, j], dq + noise[k, 1, j]


@numba.njit(cache=True, nogil=True)
def _record_command(h: Any, buffers: Any, turn: int, k: int, n: int, N: int) -> None:
    """The command into the recording, with F and the SPE, and into ``ctrl`` (MuJoCo clamps it
    to ctrlrange, as the Python loop relies on): this tick's, or with ``delay`` the previous
    tick's (``u0`` [n] before the first), the one-tick actuation delay of the 2-DOF protocol."""
    ctrl = carray(_doubles(h[CTRL]), h[NU])
    U, aadr = carray(_doubles(h[REC_U]), (N, n)), carray(_longs(h[AADR]), n)
    u0 = carray(_doubles(h[U0]), n) if h[DELAY] != 0 else U[_at(k)]
    row, at = _at(turn), h[U_AT]
    for i in range(n):
        j = _at(i)
        u = buffers[row, _at(at + i)]
        U[_at(k), j] = u
        if h[DELAY] == 0:
            ctrl[_at(aadr[j])] = u
        else:
            ctrl[_at(aadr[j])] = u0[j] if k == 0 else U[_at(k - 1), j]
    if h[MONITOR] != 0:
        carray(_doubles(h[REC_FE]), N)[_at(k)] = buffers[row, _at(h[FE_AT])]
        carray(_doubles(h[REC_SPE]), N)[_at(k)] = buffers[row, _at(h[FE_AT] + 1)]


@numba.njit(cache=True, nogil=True)
def control_tick(h: Any) -> None:
    """One control call for the run with header ``h``: at the first substep of a tick, the
    readings, the belief held (before this tick's update), the controller's fused tick and
    the command; a tick that fails its finiteness check sets ``status`` and commits nothing."""
    if h[STATUS] != 0:
        return
    sub = h[SUB]
    h[SUB] = 0 if sub + 1 >= h[NSUB] else sub + 1
    k, N, n = h[K], h[TICKS], h[N_JOINTS]
    if sub != 0 or k >= N:
        return  # a physics substep within a tick: ctrl holds
    _read_state(h, k, n, N)
    buffers, turn = carray(_doubles(h[BUFFERS]), (3, h[WIDTH])), h[TURN]
    mu, mu_p = carray(_doubles(h[REC_MU]), (N, n)), carray(_doubles(h[REC_MUP]), (N, n))
    row, at_mu, at_mu_p = _at(turn), h[MU], h[MU_P]
    for i in range(n):  # the belief held when the sensors are read, before this tick's update
        j = _at(i)
        mu[_at(k), j], mu_p[_at(k), j] = buffers[row, _at(at_mu + i)], buffers[row, _at(at_mu_p + i)]
    last = _at((turn + 2) % 3)  # the program's carry: inputs copied from the last row (x_hat)
    for i in range(h[CARRY_N]):
        buffers[row, _at(h[CARRY_TO] + i)] = buffers[last, _at(h[CARRY_FROM] + i)]
    Y, goal = carray(_doubles(h[REC_Y]), (2, N, n)), carray(_doubles(h[GOAL]), (N, n))
    goal_v = carray(_doubles(h[GOAL_V]), (N, n)) if h[GOAL_V] != 0 else goal
    ints, floats = carray(_longs(h[INTS]), h[NINTS]), carray(_doubles(h[FLOATS]), h[NFLOATS])
    if not TICK_KERNEL(buffers, turn, Y[0, _at(k)], Y[1, _at(k)], goal[_at(k)], goal_v[_at(k)], ints, floats):
        h[STATUS] = 1
        return
    turn = (turn + 1) % 3
    h[TURN] = turn
    _record_command(h, buffers, turn, k, n, N)
    h[K] = k + 1


def build_callback(registry: int, slots: int) -> Any:
    """The ``cfunc`` MuJoCo calls: the run whose MjData address is in the registry
    [slots, 2] at ``registry`` (rows of MjData address, header address), or nothing."""

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nogil=True)
    def control(m, d):  # type: ignore[no-untyped-def]
        key = _address_of(d)
        rows = carray(_longs(registry), (slots, 2))
        for s in range(slots):
            if rows[s, 0] == key:
                control_tick(carray(_longs(rows[s, 1]), HEADER))
                return

    return control
