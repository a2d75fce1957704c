"""Table I metrics on hand-built responses, and the streaming accumulator."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from factorgraph_ai.sims.metrics import (
    SETTLING_THRESHOLD,
    MetricAccumulator,
    step_response_info,
    table_row,
    trial_metrics,
)

DT = 1e-3
Q10 = -np.pi / 2


def build(y1, goal, q2=None, mu_offset=0.0):
    """Arrays for trial_metrics from a joint-1 response y1 [B, N] (q1 = q1(0) + y1)."""
    y1 = np.atleast_2d(y1)
    B, N = y1.shape
    q = np.zeros((B, N, 2))
    q[:, :, 0] = Q10 + y1
    q[:, :, 1] = goal[:, 1][:, None] if q2 is None else q2
    mu = q + mu_offset
    t = np.arange(N) * DT
    return t, q, mu


def reference_settling(t, y, yf, th=SETTLING_THRESHOLD):
    """Plain-Python settling time: scan back from the end for the last sample outside the band."""
    tol = th * abs(yf)
    for k in range(len(y) - 1, -1, -1):
        if abs(y[k] - yf) > tol:
            return np.nan if k == len(y) - 1 else t[k + 1]
    return t[0]


@pytest.mark.parametrize("step", [1.2, -0.7])
def test_first_order_response(step):
    tau = 0.4
    t = np.arange(8000) * DT
    y = step * (1 - np.exp(-t / tau))
    goal = np.array([[Q10 + step, 0.3]])
    t, q, mu = build(y[None], goal)
    m = trial_metrics(t, q, mu, goal)
    assert m["overshoot_pct"][0] == 0.0
    # |y - yf| = |step| e^{-t/tau} <= 0.005 |step|  <=>  t >= tau ln 200; first such sample.
    t_exact = tau * np.log(1 / SETTLING_THRESHOLD)
    assert t_exact <= m["settling_time_s"][0] < t_exact + DT + 1e-12
    assert m["t_s"][0] == m["settling_time_s"][0]  # no collision: t_c = 0
    assert m["settled"][0]
    np.testing.assert_allclose(m["e_ss"][0], 0.5 * abs(step) * np.exp(-t[-1] / tau), rtol=1e-6, atol=1e-15)
    assert m["rmse_belief"][0] == 0.0


@pytest.mark.parametrize("zeta", [0.2, 0.5])
@pytest.mark.parametrize("step", [0.9, -1.3])
def test_underdamped_second_order_response(zeta, step):
    wn = 4.0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.arange(12000) * DT
    y = step * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t)))
    goal = np.array([[Q10 + step, 0.0]])
    _, q, mu = build(y[None], goal)
    m = trial_metrics(t, q, mu, goal)
    os_exact = 100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2))
    np.testing.assert_allclose(m["overshoot_pct"][0], os_exact, rtol=1e-5)  # peak at t = pi/wd, sampled
    assert m["settling_time_s"][0] == reference_settling(t, y, step)
    # The envelope bound: settled no later than the envelope enters the band.
    envelope = -np.log(SETTLING_THRESHOLD * np.sqrt(1 - zeta**2)) / (zeta * wn)
    assert m["settling_time_s"][0] <= envelope + DT
    # and not before the peak.
    assert m["settling_time_s"][0] > np.pi / wd


def test_overshoot_is_zero_when_never_passing_and_never_settling_counts_T_minus_tc():
    t = np.arange(5000) * DT
    y = 0.5 * t / t[-1]  # a ramp that stops at half the step
    goal = np.array([[Q10 + 1.0, 0.0]])
    _, q, mu = build(y[None], goal)
    m = trial_metrics(t, q, mu, goal, collision_start=1.5, T=5.0)
    assert m["overshoot_pct"][0] == 0.0
    assert not m["settled"][0] and np.isnan(m["settling_time_s"][0])
    assert m["t_s"][0] == pytest.approx(5.0 - 1.5)


def test_settling_time_minus_collision_start_and_unbatched_input():
    t = np.arange(6000) * DT
    y = np.where(t < 2.0, 0.0, 0.8)  # blocked until 2 s, then jumps to the goal
    goal = np.array([Q10 + 0.8, 0.1])
    _, q, mu = build(y[None], goal[None])
    m = trial_metrics(t, q[0], mu[0], goal, collision_start=1.2)
    assert np.ndim(m["t_s"]) == 0
    assert m["settling_time_s"] == pytest.approx(2.0)
    assert m["t_s"] == pytest.approx(0.8)
    assert m["overshoot_pct"] == 0.0


def test_band_is_relative_to_the_step_size():
    t = np.arange(3000) * DT
    yf = 2.0
    y = np.full(3000, yf)
    y[:1000] = 0.0
    y[1500] = yf + 0.0099  # inside 0.5 % of the step (0.01)
    y[2000] = yf - 0.0101  # just outside
    goal = np.array([[Q10 + yf, 0.0]])
    _, q, mu = build(y[None], goal)
    m = trial_metrics(t, q, mu, goal)
    assert m["settling_time_s"][0] == pytest.approx(t[2001])
    np.testing.assert_allclose(m["overshoot_pct"][0], 100 * 0.0099 / 2.0)


def test_e_ss_and_rmse_on_known_offsets():
    N = 1000
    t = np.arange(N) * DT
    goal = np.array([[0.3, -0.4], [1.0, 0.5]])
    q = np.zeros((2, N, 2))
    q[:, :, 0] = Q10
    q[:, -1, :] = goal + np.array([[0.01, -0.03], [0.0, 0.2]])
    mu = q + np.array([0.1, -0.3])[None, None, :]  # constant belief error per joint
    m = trial_metrics(t, q, mu, goal)
    np.testing.assert_allclose(m["e_ss"], [0.02, 0.1])
    np.testing.assert_allclose(m["rmse_belief"], [0.2, 0.2])
    # A sinusoidal belief error of amplitude A has RMS A / sqrt(2) (whole periods).
    mu2 = q.copy()
    mu2[:, :, 0] += 0.4 * np.sin(2 * np.pi * 5 * t)
    np.testing.assert_allclose(
        trial_metrics(t, q, mu2, goal)["rmse_belief"], 0.5 * 0.4 / np.sqrt(2), rtol=1e-9
    )


def test_table_row_means():
    m = {
        "e_ss": np.array([1.0, 3.0]),
        "t_s": np.array([2.0, 4.0]),
        "overshoot_pct": np.array([0.0, 10.0]),
        "rmse_belief": np.array([0.1, 0.3]),
        "settled": np.array([True, False]),
    }
    r = table_row(m)
    assert r == {"e_ss": 2.0, "t_s": 3.0, "os": 5.0, "rmse": pytest.approx(0.2), "n": 2, "n_settled": 1}


def test_step_response_info_direct():
    t = np.arange(4) * 1.0
    y = np.array([[0.0, 1.2, 0.99, 1.0], [0.0, -0.5, -1.0, -1.0]])
    os_, ts = step_response_info(t, y, np.array([1.0, -1.0]))
    np.testing.assert_allclose(os_, [20.0, 0.0])
    # Trial 0: |0.99 - 1| = 0.01 > 0.005, so sample 2 is still outside; settled from t[3].
    np.testing.assert_array_equal(ts, [3.0, 2.0])
    # Never outside: settled from the first sample; last sample outside: never settled.
    _, ts2 = step_response_info(
        t, np.array([[1.0, 1.0, 1.0, 1.0], [0.0, 1.0, 1.0, 0.5]]), np.array([1.0, 1.0])
    )
    assert ts2[0] == 0.0 and np.isnan(ts2[1])


def _stream(t, q, mu, goal, tc, T):
    acc = MetricAccumulator(goal, tc, T=T)
    for i in range(len(t)):
        acc.update(t[i], q[:, i], None, None, mu[:, i])
    return acc.result()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), B=st.integers(1, 5), N=st.integers(2, 400))
def test_accumulator_equals_batch_metrics(seed, B, N):
    rng = np.random.default_rng(seed)
    t = np.arange(N) * DT
    goal = rng.uniform(-1.57, 1.57, (B, 2))
    tc = rng.uniform(0, 0.2, B)
    # Noisy step-like responses toward the goal, with a random chance of overshoot/steps.
    frac = 1 - np.exp(-t[None, :] / rng.uniform(0.01, 0.2, (B, 1)))
    q = np.empty((B, N, 2))
    q[:, :, 0] = Q10 + (goal[:, :1] - Q10) * frac * rng.uniform(0.9, 1.1, (B, 1))
    q[:, :, 1] = goal[:, 1:] * frac
    q += rng.normal(0, rng.choice([0.0, 1e-3, 1e-2]), q.shape)
    q[:, 0, 0] = Q10
    mu = q + rng.normal(0, 0.05, q.shape)
    T = N * DT
    batch = trial_metrics(t, q, mu, goal, tc, T=T)
    stream = _stream(t, q, mu, goal, tc, T)
    for k in ("e_ss", "overshoot_pct", "settling_time_s", "t_s", "settled"):
        np.testing.assert_array_equal(stream[k], batch[k], err_msg=k)
    np.testing.assert_allclose(stream["rmse_belief"], batch["rmse_belief"], rtol=1e-12, atol=0)


def test_accumulator_default_T_and_errors():
    t = np.arange(100) * DT
    goal = np.array([[0.0, 0.0]])
    q = np.zeros((1, 100, 2))
    q[:, :, 0] = Q10 * (1 - t / t[-1])[None]
    acc = MetricAccumulator(goal)
    with pytest.raises(ValueError, match="no tick"):
        acc.result()
    for i in range(100):
        acc.update(t[i], q[:, i], mu=q[:, i])
    r = acc.result()
    b = trial_metrics(t, q, q, goal)
    assert r["t_s"][0] == b["t_s"][0]
    with pytest.raises(ValueError, match="mu"):
        acc.update(0.1, q[:, 0])
    with pytest.raises(ValueError, match="collision_start"):
        MetricAccumulator(np.zeros((3, 2)), collision_start=[0.0, 1.0])


@pytest.mark.parametrize("band", ["step", "peak"])
def test_the_compiled_accumulator_matches_the_numpy_one(band):
    """With numba (a core dependency) MetricAccumulator.update runs compiled: the same numbers."""
    from factorgraph_ai.sims import _metrics_kernel
    from factorgraph_ai.sims.metrics import MetricAccumulator

    if _metrics_kernel.UPDATE is None:
        pytest.skip("numba is not installed: only the numpy update runs")
    rng = np.random.default_rng(6)
    goal = np.array([[0.5, 0.1], [-0.3, 0.2], [0.0, 0.0], [1.0, -1.0]])
    fast, slow = (MetricAccumulator(goal, [0.5, 0.2, 0.0, 1.0], T=1.0, band=band) for _ in range(2))
    compiled = _metrics_kernel.UPDATE
    q = np.zeros((4, 2))
    for k in range(1000):
        q += rng.normal(0, 0.01, (4, 2)) + 0.002 * (goal - q)
        mu = q + rng.normal(0, 1e-3, (4, 2))
        fast.update(k * 1e-3, q, None, None, mu)
        _metrics_kernel.UPDATE = None
        try:
            slow.update(k * 1e-3, q, None, None, mu)
        finally:
            _metrics_kernel.UPDATE = compiled
    a, b = fast.result(), slow.result()
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
