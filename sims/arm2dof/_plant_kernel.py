"""The analytic plant's Euler step and sensor read-out as loops over the batch, compiled by
numba (:func:`factorgraph_ai.kernels.jit`), plain numpy in :mod:`.plant` otherwise.

The arithmetic is :meth:`Arm2Dof.acceleration` and :meth:`Arm2Dof.step` operation for
operation, in the same order (no fast-math, so no reassociation): only sin and cos may
differ from numpy's in the last bit. ``STEP`` is None without numba.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from factorgraph_ai import kernels

__all__ = ["STEP", "SENSE", "available"]


def _step(
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    blocked: np.ndarray,
    any_blocked: bool,
    consts: np.ndarray,
) -> None:
    """One Euler step in place: consts = [a, b, d, ad - d^2, g1, g2, D1, D2, dt]."""
    a, b, d, ad_dd, g1, g2, d1, d2, dt = (
        consts[0], consts[1], consts[2], consts[3], consts[4], consts[5], consts[6], consts[7], consts[8]
    )  # fmt: skip
    for k in range(q.shape[0]):
        q1, q2, w1, w2 = q[k, 0], q[k, 1], dq[k, 0], dq[k, 1]
        if any_blocked and blocked[k]:
            dq[k, 0] = 0.0  # a frozen trial keeps q and gets q' = 0
            dq[k, 1] = 0.0
            continue
        c2 = math.cos(q2)
        hs = math.sin(q2) * b
        g12 = math.cos(q1 + q2) * g2
        r1 = tau[k, 0] - d1 * w1
        r2 = tau[k, 1] - d2 * w2
        r1 -= g1 * math.cos(q1)
        r1 -= g12
        r1 += hs * w2 * (w1 + w1 + w2)
        r2 -= g12
        r2 -= hs * w1 * w1
        c2 *= b
        inv_det = 1.0 / (ad_dd - c2 * c2)
        m12 = c2 + d
        a1 = (r1 * d - m12 * r2) * inv_det
        a2 = ((c2 + c2 + a) * r2 - m12 * r1) * inv_det
        q[k, 0] = q1 + dt * w1  # position advanced with the old velocity
        q[k, 1] = q2 + dt * w2
        dq[k, 0] = w1 + a1 * dt
        dq[k, 1] = w2 + a2 * dt


def _sense(
    q: np.ndarray, dq: np.ndarray, z: np.ndarray, s_q: float, s_dq: float, y_q: np.ndarray, y_dq: np.ndarray
) -> None:
    """y_q = q + s_q z[:, 0:2], y_q' = q' + s_dq z[:, 2:4], into the given arrays."""
    for k in range(q.shape[0]):
        y_q[k, 0] = q[k, 0] + s_q * z[k, 0]
        y_q[k, 1] = q[k, 1] + s_q * z[k, 1]
        y_dq[k, 0] = dq[k, 0] + s_dq * z[k, 2]
        y_dq[k, 1] = dq[k, 1] + s_dq * z[k, 3]


def _compile() -> tuple[Callable | None, Callable | None]:
    jit = kernels.jit()  # None: FACTORGRAPH_AI_KERNEL=numpy, or no numba
    if jit is None:
        return None, None
    return jit(_step), jit(_sense)


STEP, SENSE = _compile()


def available() -> bool:
    """Whether the compiled step is in use."""
    return STEP is not None
