"""Every script in examples/ runs, and its result is right, not just printed."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested():
    assert sorted(p.stem for p in EXAMPLES.glob("*.py")) == [
        "01_quickstart",
        "02_custom_model",
        "03_smoother",
        "04_gymnasium_loop",
        "05_gtsam_handoff",
        "06_online_smoother",
        "07_horizon",
        "mass_spring",
    ]


def test_quickstart():
    out = _load("01_quickstart").main()
    assert out["agrees"]
    np.testing.assert_allclose(out["descended"]["u"], out["mode"]["u"], atol=1e-6)


def test_custom_model_settles_where_the_two_action_priors_balance():
    # sigma_u = sigma_ol: u is the average of the PD law and m g l cos q, so at rest
    # Kp (goal - q) = m g l cos q, a sag below the goal that the docs explain
    from scipy.optimize import brentq

    ex = _load("02_custom_model")
    out = ex.main(seconds=3.0)
    mgl = ex.M * ex.GRAVITY * ex.L
    q_rest = brentq(lambda q: ex.KP * (out["goal"] - q) - mgl * np.cos(q), 0.0, out["goal"])
    assert abs(out["q"] - q_rest) < 2e-3 and abs(out["belief"][0] - out["q"]) < 1e-2


def test_smoother_is_sparse_and_agrees_with_gtsam():
    out = _load("03_smoother").main(n=2000)
    assert out["sparse"] and out["agrees"] and out["covariance"]["x"].shape == (2000, 4, 4)


def test_gymnasium_loop_moves_toward_the_goal():
    out = _load("04_gymnasium_loop").main(seconds=3.0)
    assert abs(out["q"][0] - out["goal"][0]) < 0.05


def test_gtsam_handoff_matches_our_mode():
    out = _load("05_gtsam_handoff").main()
    np.testing.assert_allclose(out["isam2"], out["ours"], atol=1e-8)


def test_online_smoother_agrees_with_gtsam_fixed_lag():
    out = _load("06_online_smoother").main(n=80)
    assert out["gtsam_diff"] < 1e-6 and out["newest"].shape == (80, 4) and out["window"].shape == (11, 4)
    np.testing.assert_allclose(out["window"][0], out["newest"][-1])


@pytest.mark.parametrize("name", ["01_quickstart", "05_gtsam_handoff", "06_online_smoother"])
def test_examples_open_with_a_drawing_of_their_graph(name):
    doc = _load(name).__doc__
    assert doc and ("--" in doc or "|" in doc)


def test_mass_spring_model_drives_the_arm_in_simulate_and_in_the_gym_env():
    out = _load("mass_spring").main(seconds=5.0)
    goal = out["goal"]
    # from hanging down (-pi/2, 0), 5 s: the integral has taken up most of the gravity sag
    assert np.max(np.abs(out["simulate"].q[-1] - goal)) < 0.03
    assert np.max(np.abs(out["gym_q"] - goal)) < 0.03
    assert np.max(np.abs(out["gym_mu"] - out["gym_q"])) < 0.01  # its beliefs track the arm


def test_horizon_example_at_one_step_is_the_uaic(tmp_path):
    out = _load("07_horizon").main(T=5.0, horizons=(1,), figure=str(tmp_path / "h.png"))
    assert out["rmse"]["horizon H=1"] == out["rmse"]["u-AIC"] and (tmp_path / "h.png").exists()
