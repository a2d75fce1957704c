"""One tick of :class:`~factorgraph_ai.sims.metrics.MetricAccumulator` as a loop over the batch,
compiled by numba (:func:`factorgraph_ai.kernels.jit`); ``UPDATE`` is None otherwise and
numpy runs the update. Every step is elementwise, in the numpy update's order, so the
numbers are the same to the bit (NaN propagates through the running maxima as np.maximum's).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from factorgraph_ai import kernels

__all__ = ["UPDATE"]


def _nan_max(a: float, b: float) -> float:
    """np.maximum(a, b): NaN when either is."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


def _update(q: np.ndarray, mu: np.ndarray, state: np.ndarray, pending: np.ndarray,
            t: float, threshold: float, peak_band: bool) -> None:  # fmt: skip
    """state rows: sq (2), q_last (2), y0, yf, sign, peak, peak_error, tol, settle: [11, B]."""
    for b in range(q.shape[0]):
        for j in range(2):
            d = q[b, j] - mu[b, j]
            state[j, b] += d * d
            state[2 + j, b] = q[b, j]
        err = (q[b, 0] - state[4, b]) - state[5, b]
        state[7, b] = _nan_max(state[7, b], state[6, b] * err)
        abs_err = abs(err)
        if peak_band:
            state[8, b] = _nan_max(state[8, b], abs_err)
            state[9, b] = threshold * state[8, b]
        outside = abs_err > state[9, b]
        if pending[b] and not outside:
            state[10, b] = t  # a sample inside the band right after an outside one
        pending[b] = outside


def _compile() -> Callable | None:
    jit = kernels.jit()  # None: FACTORGRAPH_AI_KERNEL=numpy, or no numba
    if jit is None:
        return None
    globals()["_nan_max"] = jit(_nan_max)
    return jit(_update)


UPDATE = _compile()
