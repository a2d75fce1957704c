"""The import-time warm-up (issue 19) runs each path a first user call takes: the dense
backend on both sides of its whitened-Gram limit and the sparse backend, with the three
kinds of noise parsing (full, diagonal, scalar)."""

from __future__ import annotations

import numpy as np

from factorgraph_ai import _warmup
from factorgraph_ai._dense import DenseBackend


def _rows(graph) -> int:
    return sum(f.members * f.dim for f in graph.factors)


def test_the_warm_up_graphs_lie_on_both_sides_of_the_whitened_gram_limit():
    small, large = (_warmup._smoother(steps) for steps in (2, 24))
    assert _rows(small) <= DenseBackend.WHITENED_GRAM_ABOVE < _rows(large)
    assert {f.noise.shape for f in small.factors} == {"full", "diagonal", "scalar"}


def test_the_warm_up_solves_what_it_compiles(monkeypatch):
    compiled = []
    original = _warmup.FactorGraph.compile

    def spy(graph, backend="auto"):
        fe = original(graph, backend=backend)
        compiled.append((backend, fe.layout.nz))
        return fe

    monkeypatch.setattr(_warmup.FactorGraph, "compile", spy)
    _warmup.warm_up(rounds=3, sparse_rounds=1)
    assert compiled.count(("dense", 4)) == 3 and compiled.count(("dense", 48)) == 3
    assert compiled.count(("sparse", 4)) == 1 and compiled.count(("sparse", 48)) == 1
    fe = _warmup._smoother(24).compile(backend="dense")
    assert np.all(np.isfinite(fe.covariance({"y": np.zeros((24, 1))})["x"]))
