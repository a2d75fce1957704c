"""The step metrics against an outside oracle: python-control's step_info (a test-only
dependency) on sampled second-order responses, overshoot and settling time alike."""

import control
import numpy as np
import pytest

from factorgraph_ai.sims.metrics import SETTLING_THRESHOLD, step_response_info


def _responses(seed: int, n: int = 20):
    """Damped second-order step responses to random final values of either sign, with a
    little noise: under-, critically and over-damped; some never settle in the window."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 10.0, 1e-3)
    zeta, wn = rng.uniform(0.1, 1.5, n), rng.uniform(1.0, 8.0, n)
    y_final = rng.choice([-1.0, 1.0], n) * rng.uniform(0.05, 2.0, n)
    ys = [
        y_final[b]
        * control.step_response(control.tf([wn[b] ** 2], [1, 2 * zeta[b] * wn[b], wn[b] ** 2]), t).outputs
        for b in range(n)
    ]
    y = np.array(ys) + rng.normal(0.0, 1e-5, (n, len(t)))
    return t, y, y_final


@pytest.mark.parametrize("seed", [0, 1])
def test_overshoot_and_settling_time_equal_python_controls_step_info(seed):
    t, y, y_final = _responses(seed)
    overshoot, settling = step_response_info(t, y, y_final, SETTLING_THRESHOLD, band="step")
    for b in range(len(y_final)):
        info = control.step_info(y[b], t, yfinal=y_final[b], SettlingTimeThreshold=SETTLING_THRESHOLD)
        assert overshoot[b] == pytest.approx(info["Overshoot"], rel=1e-9, abs=1e-9), b
        if np.isnan(info["SettlingTime"]):
            assert np.isnan(settling[b]), b
        else:
            assert settling[b] == pytest.approx(info["SettlingTime"], abs=1e-12), b
    assert np.isnan(settling).sum() < len(settling)  # the draws include settled responses
