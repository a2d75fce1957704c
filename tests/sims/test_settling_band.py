"""The two stepinfo settling bands: a fraction of the step size, or of the peak error."""

import numpy as np
import pytest

from factorgraph_ai.sims.arm2dof.table1 import PAPER, ROWS
from factorgraph_ai.sims.metrics import MetricAccumulator, step_response_info, trial_metrics

# one 100-trial Table I (tests/sims/conftest.py) for this module and test_table1.py: one xdist worker
pytestmark = pytest.mark.xdist_group("table1")


def away_first_response(t):
    """Moves 0.5 away from the goal (step 1) first, then approaches it exponentially."""
    return 1.0 - np.exp(-t) - 1.5 * t * np.exp(-3.0 * t) * 3.0


def test_peak_band_differs_when_the_response_first_moves_away():
    t = np.arange(0, 20, 1e-3)
    y = away_first_response(t)[None]
    _, settle_step = step_response_info(t, y, np.array([1.0]), band="step")
    _, settle_peak = step_response_info(t, y, np.array([1.0]), band="peak")
    peak_error = np.max(np.abs(y - 1.0))
    assert peak_error > 1.2  # larger than the step
    assert settle_peak[0] < settle_step[0]  # a wider band settles earlier
    # both by hand: the last sample outside the band, plus one
    for settle, width in ((settle_step[0], 0.005), (settle_peak[0], 0.005 * peak_error)):
        last_out = np.flatnonzero(np.abs(y[0] - 1.0) > width)[-1]
        assert settle == pytest.approx(t[last_out + 1])


@pytest.mark.parametrize("band", ["step", "peak"])
def test_streaming_accumulator_equals_the_batch_metrics(band):
    rng = np.random.default_rng(3)
    t = np.arange(0, 8, 1e-3)
    B = 6
    goal = rng.uniform(-1, 1, (B, 2))
    shapes = [away_first_response(t * rng.uniform(0.5, 2)) for _ in range(B)]
    q = np.stack(
        [
            np.stack([-1.0 + (goal[b, 0] + 1.0) * shapes[b], np.zeros_like(t) + goal[b, 1]], -1)
            for b in range(B)
        ]
    )
    mu = q + rng.normal(0, 1e-3, q.shape)
    batch = trial_metrics(t, q, mu, goal, band=band)
    acc = MetricAccumulator(goal, band=band)
    for k in range(len(t)):
        acc.update(t[k], q[:, k], mu=mu[:, k])
    stream = acc.result()
    for key in ("overshoot_pct", "settling_time_s", "t_s", "e_ss"):
        assert np.allclose(stream[key], batch[key], equal_nan=True), key


@pytest.mark.slow
def test_peak_band_settling_times_match_the_paper_within_one_percent(table1_by_band):
    table = table1_by_band["peak"]  # run_table1(100, settling_band="peak"), from the shared run
    for row in ROWS:
        assert table["rows"][row]["t_s"] == pytest.approx(PAPER[row]["t_s"], rel=0.01), row
