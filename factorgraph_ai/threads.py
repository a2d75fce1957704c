"""BLAS threads for small products: one.

OpenBLAS starts its worker threads for matrices of a few hundred rows. On a machine whose
cores are busy with other work, those threads wait for each other: a dense compile at
N = 30 steps took 300 ms with two threads against 4.5 ms with one (issue 19). The small
products of the dense backend and of the sparse backend's dense blocks are therefore run
with one BLAS thread; large products elsewhere keep the library's default.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from functools import cache

from threadpoolctl import ThreadpoolController


@cache
def _controller() -> ThreadpoolController:
    """Found once per process (it walks the loaded libraries, about 1 ms)."""
    return ThreadpoolController()


@contextlib.contextmanager
def small_products() -> Iterator[None]:
    """One BLAS thread inside the block (about 8 us to enter and leave)."""
    with _controller().limit(limits=1, user_api="blas"):
        yield


_controller()  # at import, outside any timed call
