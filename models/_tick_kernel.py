"""One row's fused tick (:meth:`FusedTick.tick` for an unbatched controller) compiled by numba,
when it is installed (the ``fast`` extra); ``TICK`` is None otherwise and numpy runs the tick.

The same steps as the numpy tick, in the same order: the inputs into ``now``, the integral,
the products v @ T and [v, 1] @ [R; r0] into ``next``, F and the SPE, the one finiteness
check, the command. The products sum in loop order rather than in BLAS's (and skip the maps'
zero entries), so the
results agree with the numpy tick to rounding (the pinned runs hold them to 1e-12), not
bit for bit.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import numpy as np

__all__ = ["TICK", "PLAN", "available"]

#: the names of the int plan's entries, in order (offsets within one buffer row)
PLAN = (
    "nz", "nv", "n", "y_q", "y_dq", "goal", "goal_velocity", "integral", "integral_of",
    "clamp_mode", "accumulate", "ne", "scratch", "rw", "nrw", "sensor_start", "sensor_stop",
    "u_out", "fe", "u_from", "has_limits",
)  # fmt: skip


def _products(v: np.ndarray, out: np.ndarray, ptr: np.ndarray, idx: np.ndarray, vals: np.ndarray,
              dest: np.ndarray) -> None:  # fmt: skip
    """Every column of [[T; t0], [R; r0]] (compressed by column: ``ptr``, ``idx``, ``vals``)
    dotted with [v, 1], into out[dest[j]]; a column sums its nonzero rows in order, so the
    tick's t0 (the last row) is added last, as ``v @ T + t0`` adds it."""
    for j in range(dest.shape[0]):
        s = 0.0
        for k in range(ptr[j], ptr[j + 1]):
            s += v[idx[k]] * vals[k]
        out[dest[j]] = s


def _inputs(now: np.ndarray, last: np.ndarray, p: np.ndarray, y_q: np.ndarray, y_dq: np.ndarray,
            goal: np.ndarray, gv: np.ndarray, clamp: np.ndarray) -> None:  # fmt: skip
    """This tick's inputs into ``now``, then the clamped integral I = (I_last + goal) - mu."""
    nz, n = p[0], p[2]
    for j in range(n):
        now[nz + p[3] + j] = y_q[j]
        now[nz + p[4] + j] = y_dq[j]
        now[nz + p[5] + j] = goal[j]
        if p[6] >= 0:
            now[nz + p[6] + j] = gv[j]
        if p[7] >= 0:
            x = (last[nz + p[7] + j] + goal[j]) - now[p[8] + j]
            if p[9] >= 1 and x > clamp[j]:
                x = clamp[j]
            if p[9] == 2 and x < -clamp[j]:
                x = -clamp[j]
            now[nz + p[7] + j] = x


def _command(now: np.ndarray, nxt: np.ndarray, p: np.ndarray, limits: np.ndarray) -> None:
    """z_new into place, then u: u_now + du (AIC) or mu_u (u-AIC), clipped to the limits."""
    nz, n, ne, scratch, u_out, u_from = p[0], p[2], p[11], p[12], p[17], p[19]
    if ne > 0:
        for j in range(nz):
            nxt[j] = nxt[scratch + j]
    if p[10] == 0 and p[20] == 0:
        return  # u is mu_u itself
    for j in range(n):
        if p[10] == 1:
            u = now[u_out + j] + nxt[scratch + nz + u_from + j]
        else:
            u = nxt[u_from + j]
        if p[20] == 1:
            u = min(u, limits[j])  # finite here: the check has passed
            u = max(u, -limits[j])
        nxt[u_out + j] = u


def _tick(buffers: np.ndarray, turn: int, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray,
          gv: np.ndarray, p: np.ndarray, ptr: np.ndarray, idx: np.ndarray, vals: np.ndarray,
          dest: np.ndarray, bounds: np.ndarray, log_norm: float) -> bool:  # fmt: skip
    """The whole tick on buffers [3, width]; False (nothing committed) when v is not finite.
    ``bounds``: [integral clamp, torque limits], [2, n]."""
    now, nxt, last = buffers[turn], buffers[(turn + 1) % 3], buffers[(turn + 2) % 3]
    _inputs(now, last, p, y_q, y_dq, goal, gv, bounds[0])
    nv, rw, nrw = p[1], p[13], p[14]
    _products(now, nxt, ptr, idx, vals, dest)
    f = 0.0
    for j in range(nrw):
        f += nxt[rw + j] * nxt[rw + j]
    spe = 0.0
    for j in range(p[15], p[16]):
        spe += nxt[rw + j] * nxt[rw + j]
    if not math.isfinite(f + nxt[rw + nrw]):
        for i in range(nv):
            if not math.isfinite(now[i]):
                return False
    nxt[p[18]] = 0.5 * f + log_norm
    nxt[p[18] + 1] = spe
    _command(now, nxt, p, bounds[1])
    return True


def _compile() -> Callable | None:
    if os.environ.get("FACTORGRAPH_AI_KERNEL", "numba") == "numpy":
        return None
    try:
        import numba
    except ImportError:
        return None
    jit = numba.njit(cache=True, nogil=True)
    for name in ("_products", "_inputs", "_command"):
        globals()[name] = jit(globals()[name])
    return jit(_tick)


TICK = _compile()


def available() -> bool:
    """Whether the compiled tick is in use."""
    return TICK is not None
