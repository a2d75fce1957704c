"""bench core's packed batch tick (issue 23): the compiled sum over the fused map's nonzeros
and its numpy twin give the dense product ``concat([z, w]) @ T + t0``."""

from __future__ import annotations

import numpy as np
import pytest

from factorgraph_ai.benchmarks import bench_core


def _oracle(tmat, t0, parts):
    return np.concatenate(parts, axis=-1) @ tmat + t0


@pytest.mark.parametrize("lead", [(1,), (5,), (2, 3)])
@pytest.mark.parametrize("compiled", [True, False])
def test_packed_tick_is_the_fused_product(lead, compiled, monkeypatch):
    rng = np.random.default_rng(len(lead) + lead[0])
    tmat = rng.normal(size=(9, 4)) * (rng.uniform(size=(9, 4)) < 0.4)  # sparse, as a tick map is
    t0 = rng.normal(size=4)
    beliefs = [rng.normal(size=(*lead, 3)), rng.normal(size=(*lead, 2))]
    if not compiled:
        monkeypatch.setattr(bench_core, "_SUM_COLUMNS", None)
    product = bench_core._packed_tick(tmat, t0, beliefs, lead)
    for _ in range(2):  # new inputs each tick; the beliefs stay packed
        inputs = [rng.normal(size=(*lead, 4))]
        z = product(inputs)
        assert z.shape == (*lead, 4)
        np.testing.assert_allclose(z, _oracle(tmat, t0, beliefs + inputs), rtol=1e-12, atol=1e-12)


def test_compiled_sum_equals_its_python_twin():
    rng = np.random.default_rng(3)
    if bench_core._SUM_COLUMNS is None:
        pytest.skip("numba is off (FACTORGRAPH_AI_KERNEL=numpy): no compiled kernel to compare")
    v = rng.normal(size=(6, 8))
    ptr = np.array([0, 2, 2, 5], dtype=np.int64)
    idx = np.array([0, 4, 1, 2, 5], dtype=np.int64)
    vals = rng.normal(size=5)
    a, b = np.empty((3, 8)), np.empty((3, 8))
    bench_core._SUM_COLUMNS(v, ptr, idx, vals, a)
    bench_core._sum_columns(v, ptr, idx, vals, b)
    assert np.array_equal(a, b)  # the same terms in the same order
    assert np.array_equal(a[1], np.zeros(8))  # an empty column is zero


def test_bench_core_measures_agreeing_ticks():
    figures = bench_core.measure(4)  # asserts inside that compiled and hand-written agree
    assert figures["compiled_us"] > 0 and figures["handwritten_us"] > 0
