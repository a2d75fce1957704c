"""Timing helpers shared by the benchmarks."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from factorgraph_ai.files import write_json as write_json_file
from factorgraph_ai.provenance import stamp


def best_per_call_us(fn: Callable[[], object], repeat: int = 7, number: int | None = None) -> float:
    """Best-of-``repeat`` mean time of one call, in microseconds (the usual timeit protocol)."""
    if number is None:  # aim for about 20 ms per repeat
        number, elapsed = 1, 0.0
        while elapsed < 0.02:
            start = time.perf_counter()
            for _ in range(number):
                fn()
            elapsed = time.perf_counter() - start
            number *= 2
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best * 1e6


def write_json(path: str | os.PathLike | None, payload: dict) -> None:
    """Write ``payload`` to ``path`` (nothing when no path was asked for) and say so."""
    if path:
        write_json_file(path, stamp(payload))
        print(f"wrote {path}")
