"""The fused tick (:meth:`FusedTick.tick`) compiled by numba (a core dependency, through
:func:`factorgraph_ai.kernels.jit`): ``TICK`` one row's whole tick, ``TICK_BATCH`` a batch's,
row by row. None with ``FACTORGRAPH_AI_KERNEL=numpy`` (or no numba): numpy runs the tick.

The same steps as the numpy tick, in the same order: the inputs into ``now``, the integral,
the products v @ T and [v, 1] @ [R; r0] into ``next``, F and the SPE, the one finiteness
check, the command. The products sum in loop order rather than in BLAS's (and skip the maps'
zero entries): a row's results agree with numpy's (a BLAS gemv, which sums in blocks) to
rounding (the pinned runs hold them to 1e-12); a batch's, summed with fused multiply-adds, are
its BLAS matmul's bit for bit on the machines we run (a gemm kernel sums each entry in row
order with FMAs), as the pinned Table I run checks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from factorgraph_ai import kernels

__all__ = ["TICK", "TICK_BATCH", "PLAN", "available"]

#: the names of the int plan's entries, in order (offsets within one buffer row)
PLAN = (
    "nz", "nv", "n", "y_q", "y_dq", "goal", "goal_velocity", "integral", "integral_of",
    "clamp_mode", "accumulate", "ne", "scratch", "rw", "nrw", "sensor_start", "sensor_stop",
    "u_out", "fe", "u_from", "has_limits", "columns", "nnz",
)  # fmt: skip
_P = len(PLAN)


def _products(v: np.ndarray, out: np.ndarray, ptr: np.ndarray, idx: np.ndarray, vals: np.ndarray,
              dest: np.ndarray, columns: int, fused: bool) -> None:  # fmt: skip
    """The first ``columns`` columns of [[T; t0], [R; r0]] (compressed by column: ``ptr``,
    ``idx``, ``vals``) dotted with [v, 1], into out[dest[j]]. A column sums its nonzero rows
    in order; ``fused``: with fused multiply-adds, as the BLAS kernel of a batch's matmul does
    (bit for bit, checked by the pinned Table I run). t0, the last row, comes last: 1 * t0 + s
    is the rounded s + t0 of ``v @ T + t0``.

    Every index is read as unsigned (``_at``): a signed one makes numba wrap negative indices
    around, a compare and select per access that halved the product's speed (0.23 -> 0.12 us
    for the Panda's u-AIC, issue 23); the indices are never negative, the sums the same."""
    for j in range(columns):
        s = 0.0
        start, stop = _at(ptr[j]), _at(ptr[j + 1])
        if fused:
            for k in range(start, stop):
                s = _fma(v[_at(idx[k])], vals[k], s)
        else:
            for k in range(start, stop):
                s += v[_at(idx[k])] * vals[k]
        out[_at(dest[j])] = s


def _inputs(now: np.ndarray, last: np.ndarray, p: np.ndarray, y_q: np.ndarray, y_dq: np.ndarray,
            goal: np.ndarray, gv: np.ndarray, clamp: np.ndarray) -> None:  # fmt: skip
    """This tick's inputs into ``now``, then the clamped integral I = (I_last + goal) - mu."""
    nz, n = p[0], p[2]
    for j in range(n):
        now[_at(nz + p[3] + j)] = y_q[j]
        now[_at(nz + p[4] + j)] = y_dq[j]
        now[_at(nz + p[5] + j)] = goal[j]
        if p[6] >= 0:
            now[_at(nz + p[6] + j)] = gv[j]
        if p[7] >= 0:
            x = (last[_at(nz + p[7] + j)] + goal[j]) - now[_at(p[8] + j)]
            if p[9] >= 1 and x > clamp[j]:
                x = clamp[j]
            if p[9] == 2 and x < -clamp[j]:
                x = -clamp[j]
            now[_at(nz + p[7] + j)] = x


def _command(now: np.ndarray, nxt: np.ndarray, p: np.ndarray, limits: np.ndarray) -> None:
    """z_new into place, then u: u_now + du (AIC) or mu_u (u-AIC), clipped to the limits."""
    nz, n, ne, scratch, u_out, u_from = p[0], p[2], p[11], p[12], p[17], p[19]
    if ne > 0:
        for j in range(nz):
            nxt[j] = nxt[_at(scratch + j)]
    if p[10] == 0 and p[20] == 0:
        return  # u is mu_u itself
    for j in range(n):
        if p[10] == 1:
            u = now[_at(u_out + j)] + nxt[_at(scratch + nz + u_from + j)]
        else:
            u = nxt[_at(u_from + j)]
        if p[20] == 1:
            u = min(u, limits[j])  # finite here: the check has passed
            u = max(u, -limits[j])
        nxt[_at(u_out + j)] = u


def _outputs(now: np.ndarray, nxt: np.ndarray, p: np.ndarray, ptr: np.ndarray, idx: np.ndarray,
             vals: np.ndarray, dest: np.ndarray, limits: np.ndarray, log_norm: float) -> bool:  # fmt: skip
    """The products, F and the SPE into ``next``, then (F finite, or v) the command."""
    rw, nrw = p[13], p[14]
    _products(now, nxt, ptr, idx, vals, dest, dest.shape[0], False)
    f = 0.0
    for j in range(nrw):
        f += nxt[_at(rw + j)] * nxt[_at(rw + j)]
    spe = 0.0
    for j in range(p[15], p[16]):
        spe += nxt[_at(rw + j)] * nxt[_at(rw + j)]
    if not math.isfinite(f + nxt[_at(rw + nrw)]):
        return False  # NaN or inf in v, or a product that overflowed: nothing is committed
    nxt[_at(p[18])] = 0.5 * f + log_norm
    nxt[_at(p[18] + 1)] = spe
    _command(now, nxt, p, limits)
    return True


def _tick(buffers: np.ndarray, turn: int, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray,
          gv: np.ndarray, ints: np.ndarray, floats: np.ndarray) -> bool:  # fmt: skip
    """The whole tick on buffers [3, width]; False (nothing committed) when v is not finite.

    Packed (few arguments: each costs the call time): ``ints`` = [plan | ptr | idx | dest],
    ``floats`` = [vals | integral clamp (n) | torque limits (n) | log_norm]."""
    p = ints[:_P]
    n, columns, nnz = p[2], p[21], p[22]
    ptr = ints[_P : _P + columns + 1]
    idx = ints[_P + columns + 1 : _P + columns + 1 + nnz]
    dest = ints[_P + columns + 1 + nnz : _P + 2 * columns + 1 + nnz]
    now, nxt, last = buffers[turn], buffers[(turn + 1) % 3], buffers[(turn + 2) % 3]
    _inputs(now, last, p, y_q, y_dq, goal, gv, floats[nnz : nnz + n])
    limits = floats[nnz + n : nnz + 2 * n]
    return _outputs(now, nxt, p, ptr, idx, floats[:nnz], dest, limits, floats[nnz + 2 * n])


def _batch_inputs(buffers: np.ndarray, turn: int, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray,
                  gv: np.ndarray, p: np.ndarray, clamp: np.ndarray) -> bool:  # fmt: skip
    """A batch's inputs and integrals into ``now`` [B, width], row by row; whether every entry
    of every v is finite (the numpy batch's check)."""
    ok = True
    for b in range(buffers.shape[1]):
        now = buffers[turn, b]
        _inputs(now, buffers[(turn + 2) % 3, b], p, y_q[b], y_dq[b], goal[b], gv[b], clamp)
        for i in range(p[1]):
            ok = ok and math.isfinite(now[i])
    return ok


def _tick_batch(buffers: np.ndarray, turn: int, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray,
                gv: np.ndarray, p: np.ndarray, ptr: np.ndarray, idx: np.ndarray, vals: np.ndarray,
                dest: np.ndarray, bounds: np.ndarray, columns: int) -> bool:  # fmt: skip
    """A batch's tick on buffers [3, B, width]: every row's inputs and the check, then each
    row's product (the tick map's ``columns`` only: a batch reads F and the SPE on demand)
    and command."""
    if not _batch_inputs(buffers, turn, y_q, y_dq, goal, gv, p, bounds[0]):
        return False
    for b in range(buffers.shape[1]):
        now, nxt = buffers[turn, b], buffers[(turn + 1) % 3, b]
        _products(now, nxt, ptr, idx, vals, dest, columns, True)
        _command(now, nxt, p, bounds[1])
    return True


def _fma_intrinsic() -> Callable:
    """x * y + z rounded once (LLVM's fma; Python 3.11's math has none)."""
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def fma(typingctx, x, y, z):  # type: ignore[no-untyped-def]
        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            d = ir.DoubleType()
            fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
            return builder.call(fn, args)

        return types.float64(types.float64, types.float64, types.float64), codegen

    return fma


def _at(i: int) -> int:
    """An index read as unsigned (numba then skips the wrap-around of negative indices)."""
    return np.uint64(i)  # type: ignore[return-value]


def _fma(x: float, y: float, z: float) -> float:
    """x * y + z (numpy fallback, never called on the hot path: numba replaces it)."""
    return x * y + z


def _compile() -> tuple[Callable | None, Callable | None]:
    if kernels.jit() is None:  # FACTORGRAPH_AI_KERNEL=numpy, or no numba
        return None, None
    import numba

    # without numba's reference counting: a tick allocates nothing, and each of the views it
    # takes of its buffers (a dozen) would pay an atomic incref and decref, a third of the
    # tick's time (0.19 of 0.56 us for the Panda's u-AIC, issue 23); the numbers are the same
    options: dict[str, Any] = {"cache": True, "nogil": True, "_nrt": False}  # _nrt: untyped in numba
    jit = numba.njit(**options)
    globals()["_fma"] = _fma_intrinsic()
    for name in ("_at", "_products", "_inputs", "_command", "_outputs", "_batch_inputs"):
        globals()[name] = jit(globals()[name])
    return jit(_tick), jit(_tick_batch)


TICK, TICK_BATCH = _compile()


def available() -> bool:
    """Whether the compiled tick is in use."""
    return TICK is not None
