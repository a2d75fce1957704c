"""BLAS threads for small products: one.

OpenBLAS starts its worker threads for matrices of a few hundred rows. On a machine whose
cores are busy with other work, those threads wait for each other: a dense compile at
N = 30 steps took 300 ms with two threads against 4.5 ms with one (issue 19). The small
products of the dense backend and of the sparse backend's dense blocks are therefore run
with one BLAS thread; large products elsewhere keep the library's default.

threadpoolctl finds the BLAS libraries once per process; entering and leaving the block
then calls each library's own get/set_num_threads directly (about 3 us), not
``ThreadpoolController.limit`` (about 40 us: it rebuilds its bookkeeping every time), which
was a tenth of a cold 5-step declare + solve.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from functools import cache

from threadpoolctl import ThreadpoolController


@cache
def _blas_libraries() -> tuple:
    """The loaded BLAS libraries' controllers, found once per process (walking the loaded
    libraries costs about 1 ms)."""
    controller = ThreadpoolController()
    return tuple(lib for lib in controller.lib_controllers if lib.user_api == "blas")


@contextlib.contextmanager
def small_products() -> Iterator[None]:
    """One BLAS thread inside the block; each library's own setting restored on leaving."""
    libraries = _blas_libraries()
    before = [lib.num_threads for lib in libraries]
    for lib, threads in zip(libraries, before):
        if threads != 1:
            lib.set_num_threads(1)
    try:
        yield
    finally:
        for lib, threads in zip(libraries, before):
            if threads != 1:
                lib.set_num_threads(threads)


_blas_libraries()  # at import, outside any timed call
