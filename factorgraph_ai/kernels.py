"""Whether the compiled kernels run: numba's ``njit`` when numba imports and
``FACTORGRAPH_AI_KERNEL`` is not ``numpy``, else None (every kernel has a numpy twin).

The controllers' tick, the analytic plant and Table I's accumulator each compile their loops
through :func:`jit`, so one switch turns them all to their numpy twins (tests run both ways).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

__all__ = ["jit", "KERNEL_VARIABLE"]

KERNEL_VARIABLE = "FACTORGRAPH_AI_KERNEL"


def jit() -> Callable[[Any], Any] | None:
    """``numba.njit(cache=True, nogil=True)``, or None for the numpy paths."""
    if os.environ.get(KERNEL_VARIABLE, "numba") == "numpy":
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba.njit(cache=True, nogil=True)
