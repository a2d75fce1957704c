"""The fused tick (models/_tick.py): its read-outs are the compiled free energy, a tick that
meets NaN commits nothing, and a batch reads out what single trials do."""

import numpy as np
import pytest

from factorgraph_ai import DataError
from factorgraph_ai.models import AIC, UAIC

CONTROLLERS = {
    "AIC": lambda: AIC(preset="paper-panda"),
    "u-AIC paper": lambda: UAIC(preset="paper-panda"),
    "u-AIC matlab, clipped": lambda: UAIC(preset="paper-2dof", torque_limits=5.0),
    "u-AIC smoothing, control cost": lambda: UAIC(
        2, Kp=50.0, Kd=10.0, Ki=0.1, smoothing=0.5, control_cost=2.0
    ),
}


def _inputs(n, k, rng):
    base = np.linspace(-0.5, 0.5, n)
    return base + rng.normal(0, 0.01, n), rng.normal(0, 0.01, n), base + 0.1 * np.sin(k / 50), np.zeros(n)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_the_read_outs_are_the_compiled_free_energy(name):
    c = CONTROLLERS[name]()
    c.reset(np.linspace(-0.5, 0.5, c.n))
    rng = np.random.default_rng(0)
    for k in range(30):
        c.step(*_inputs(c.n, k, rng))
        beliefs, data = c.beliefs(), c.tick_data()
        assert c.free_energy == pytest.approx(c.fe.value(beliefs, data), rel=1e-12, abs=1e-12)
        z, w = c.fe.pack_beliefs(beliefs)[0], c.fe.pack_data(data)[0]
        spe = c.fe.term_quadratic(c._sensor_factor, z, w)
        assert c.spe == pytest.approx(spe, rel=1e-10, abs=1e-14)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_a_tick_that_meets_nan_commits_nothing(name):
    hit, clean = CONTROLLERS[name](), CONTROLLERS[name]()
    for c in (hit, clean):
        c.reset(np.linspace(-0.5, 0.5, c.n))
    rng = np.random.default_rng(1)
    for k in range(40):
        inputs = _inputs(hit.n, k, rng)
        if k == 20:
            before = (hit.z.copy(), hit.u.copy(), hit.free_energy, hit.tick_data())
            with pytest.raises(DataError, match="input 'y_q' contains NaN"):
                hit.step(np.full(hit.n, np.nan), *inputs[1:])
            after = (hit.z, hit.u, hit.free_energy, hit.tick_data())
            np.testing.assert_array_equal(after[0], before[0])
            np.testing.assert_array_equal(after[1], before[1])
            assert after[2] == before[2]
            for key, value in before[3].items():
                np.testing.assert_array_equal(after[3][key], value, err_msg=key)
        np.testing.assert_array_equal(hit.step(*inputs), clean.step(*inputs))
        assert hit.free_energy == clean.free_energy


def test_a_batch_reads_out_what_single_trials_do():
    rng = np.random.default_rng(2)
    offsets = np.array([0.0, 0.05, -0.1])
    batched = UAIC(preset="paper-2dof").reset(np.full((3, 2), -np.pi / 2))
    singles = [UAIC(preset="paper-2dof").reset(np.full(2, -np.pi / 2)) for _ in offsets]
    for k in range(50):
        y_q, y_dq, goal, _ = _inputs(2, k, rng)
        batched.step(y_q + offsets[:, None], np.tile(y_dq, (3, 1)), goal)
        for c, off in zip(singles, offsets):
            c.step(y_q + off, y_dq, goal)
        np.testing.assert_allclose(batched.free_energy, [c.free_energy for c in singles], rtol=1e-12)
        np.testing.assert_allclose(batched.spe, [c.spe for c in singles], rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_the_compiled_tick_matches_the_numpy_tick(name):
    """With numba (a core dependency) an unbatched tick runs compiled; both agree to 1e-12."""
    from factorgraph_ai.models import _tick_kernel

    if not _tick_kernel.available():
        pytest.skip("numba is not installed: only the numpy tick runs")
    fast, slow = CONTROLLERS[name](), CONTROLLERS[name]()
    for c in (fast, slow):
        c.reset(np.linspace(-0.5, 0.5, c.n))
    rng = np.random.default_rng(4)
    compiled = _tick_kernel.TICK
    for k in range(200):
        inputs = _inputs(fast.n, k, rng)
        u_fast = fast.step(*inputs).copy()
        _tick_kernel.TICK = None
        try:
            u_slow = slow.step(*inputs).copy()
        finally:
            _tick_kernel.TICK = compiled
        np.testing.assert_allclose(u_fast, u_slow, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast.z, slow.z, rtol=1e-12, atol=1e-12)
        assert fast.free_energy == pytest.approx(slow.free_energy, rel=1e-12, abs=1e-12)
        assert fast.spe == pytest.approx(slow.spe, rel=1e-12, abs=1e-12)


def test_the_compiled_batch_tick_matches_the_numpy_batch_tick():
    """A batch ticks compiled too (row by row, FMAs as BLAS's matmul); it agrees to 1e-12."""
    from factorgraph_ai.models import _tick_kernel

    if not _tick_kernel.available():
        pytest.skip("numba is not installed: only the numpy tick runs")
    rng = np.random.default_rng(5)
    offsets = np.array([0.0, 0.05, -0.1, 0.2])[:, None]
    for make in (lambda: UAIC(preset="paper-2dof"), lambda: AIC(preset="paper-2dof")):
        fast, slow = make(), make()
        for c in (fast, slow):
            c.reset(np.full((4, 2), -np.pi / 2))
        compiled = _tick_kernel.TICK_BATCH
        for k in range(200):
            y_q, y_dq, goal, _ = _inputs(2, k, rng)
            inputs = (y_q + offsets, np.tile(y_dq, (4, 1)), np.tile(goal, (4, 1)))
            u_fast = fast.step(*inputs).copy()
            _tick_kernel.TICK_BATCH = None
            try:
                u_slow = slow.step(*inputs).copy()
            finally:
                _tick_kernel.TICK_BATCH = compiled
            np.testing.assert_allclose(u_fast, u_slow, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(fast.z, slow.z, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast.free_energy, slow.free_energy, rtol=1e-12)
