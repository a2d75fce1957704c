"""The fused tick compiled with numba (the ``fast`` extra), one row of the batch at a time.

The same arithmetic as :meth:`FusedTick._numpy_tick`, written as loops: numba turns the
whole tick (inputs, integral, the one product, the read-outs, the command) into one call of
about a microsecond, where numpy pays its per-call overhead for each of a dozen operations.
The product accumulates each output in input order, ``o_j = (sum_i v_i M_ij) + c_j``; a
BLAS product sums in blocks, so the two agree to rounding (about 1e-16 relative), not bit
for bit; tests/sims/test_pinned_runs.py holds both to the same pinned runs.

``plan`` holds the offsets of a buffer row (see FusedTick); its entries are named by the
``P_*`` indices below, shared with models/_tick.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._tick import (
    P_ACCUMULATE,
    P_C,
    P_CLAMP,
    P_DATA,
    P_FE,
    P_GOAL,
    P_GV,
    P_I,
    P_INDICES,
    P_INDPTR,
    P_LIMIT,
    P_N,
    P_NO,
    P_NRW,
    P_NV,
    P_Q,
    P_S0,
    P_S1,
    P_U_OUT,
    P_U_SRC,
    P_V0,
    P_YDQ,
    P_YQ,
)


@njit(cache=True, nogil=True)
def _write_inputs(now, last, plan, consts, y_q, y_dq, goal, goal_velocity):  # pragma: no cover
    """The sensors, the goal and its velocity into v; the integral (I_last + goal) - mu, clamped."""
    n = plan[P_N]
    for i in range(n):
        now[plan[P_YQ] + i] = y_q[i]
        now[plan[P_YDQ] + i] = y_dq[i]
        now[plan[P_GOAL] + i] = goal[i]
    if plan[P_GV] >= 0:
        for i in range(n):
            now[plan[P_GV] + i] = goal_velocity[i]
    if plan[P_I] >= 0:
        for i in range(n):
            x = last[plan[P_I] + i] + goal[i]
            x = x - now[plan[P_Q] + i]
            if plan[P_CLAMP] >= 1 and x > consts[1 + i]:
                x = consts[1 + i]
            if plan[P_CLAMP] == 2 and x < -consts[1 + i]:
                x = -consts[1 + i]
            now[plan[P_I] + i] = x


@njit(cache=True, nogil=True)
def _all_finite(now, plan):  # pragma: no cover
    """One check of v per tick: its sum; the entries one by one only when the sum is not finite
    (finite entries can overflow the sum, and then the tick goes on)."""
    v0, nv = plan[P_V0], plan[P_NV]
    total = 0.0
    for i in range(nv):
        total += now[v0 + i]
    if np.isfinite(total):
        return True
    for i in range(nv):
        if not np.isfinite(now[v0 + i]):
            return False
    return True


@njit(cache=True, nogil=True)
def _product(now, nxt, plan, consts):  # pragma: no cover
    """o = v @ M + c into the next buffer's [rw, extra, z], over M's non-zeros row by row: each
    output sums its products in input order, as the dense loop would (a zero adds nothing)."""
    v0, nv, no = plan[P_V0], plan[P_NV], plan[P_NO]
    indptr, indices, data = plan[P_INDPTR], plan[P_INDICES], plan[P_DATA]
    for j in range(no):
        nxt[j] = 0.0
    for i in range(nv):
        vi = now[v0 + i]
        if vi != 0.0:
            for k in range(plan[indptr + i], plan[indptr + i + 1]):
                nxt[plan[indices + k]] += vi * consts[data + k]
    c = plan[P_C]
    for j in range(no):
        nxt[j] += consts[c + j]


@njit(cache=True, nogil=True)
def _readouts_and_command(now, nxt, plan, consts):  # pragma: no cover
    """F = 1/2 |rw|^2 + log_norm, the sensor factor's SPE, and the command u (clipped)."""
    f = 0.0
    for j in range(plan[P_NRW]):
        f += nxt[j] * nxt[j]
    spe = 0.0
    for j in range(plan[P_S0], plan[P_S1]):
        spe += nxt[j] * nxt[j]
    nxt[plan[P_FE]] = 0.5 * f + consts[0]
    nxt[plan[P_FE] + 1] = spe
    n, src, out = plan[P_N], plan[P_U_SRC], plan[P_U_OUT]
    for i in range(n):
        x = nxt[src + i]
        if plan[P_ACCUMULATE] == 1:
            x = now[out + i] + x
        if plan[P_LIMIT] == 1:
            limit = consts[1 + n + i]
            x = max(min(x, limit), -limit)
        nxt[out + i] = x


@njit(cache=True, nogil=True)
def _row(now, nxt, last, plan, consts, y_q, y_dq, goal, goal_velocity):  # pragma: no cover
    _write_inputs(now, last, plan, consts, y_q, y_dq, goal, goal_velocity)
    if not _all_finite(now, plan):
        return False
    _product(now, nxt, plan, consts)
    _readouts_and_command(now, nxt, plan, consts)
    return True


@njit(cache=True, nogil=True)
def tick_single(buffers, turn, plan, consts, y_q, y_dq, goal, goal_velocity):  # pragma: no cover
    """One unbatched tick on buffers [3, L]; False when v holds NaN or inf (nothing committed)."""
    return _row(
        buffers[turn],
        buffers[(turn + 1) % 3],
        buffers[(turn + 2) % 3],
        plan,
        consts,
        y_q,
        y_dq,
        goal,
        goal_velocity,
    )


@njit(cache=True, nogil=True)
def tick_batch(buffers, turn, plan, consts, y_q, y_dq, goal, goal_velocity):  # pragma: no cover
    """A batched tick on buffers [3, B, L] with inputs [B, n]; False when a row's v is not finite."""
    now, nxt, last = buffers[turn], buffers[(turn + 1) % 3], buffers[(turn + 2) % 3]
    ok = True
    for b in range(now.shape[0]):
        ok &= _row(now[b], nxt[b], last[b], plan, consts, y_q[b], y_dq[b], goal[b], goal_velocity[b])
    return ok
