"""The studies of the paper's Panda claims (sims/panda/studies/): the JSON contracts of
``fgai panda feedforward`` and ``fgai panda disturbance``, the feed-forward's derived
reference acceleration and its full-feedback weighting. The other studies run in the
report's quick mode (tests/sims/test_panda_report.py)."""

import json

import numpy as np
import pytest

from factorgraph_ai.cli import main
from factorgraph_ai.models import make_controller
from factorgraph_ai.sims.panda import TRACKING_BASE_POSE
from factorgraph_ai.sims.panda.controllers import InverseDynamicsFeedforward
from factorgraph_ai.sims.panda.studies import STUDIES

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _study(tmp_path, name, capsys):
    path, png = tmp_path / f"{name}.json", tmp_path / f"{name}.png"
    assert main(["panda", name, "--quick", "--json", str(path), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert STUDIES[name].words in out
    assert any(f"[{w}] " in out for w in ("holds", "FAILS", "not comparable"))
    assert png.read_bytes()[:8] == PNG_MAGIC
    return json.loads(path.read_text())


def test_feedforward_json_contract(tmp_path, capsys):
    data = _study(tmp_path, "feedforward", capsys)
    keys = {"uaic_tracking_rmse", "full_feedback_tracking_rmse", "belief_feedforward_tracking_rmse"}
    assert keys <= set(data)
    assert len(data["sigma_ol"]) == len(data["tracking_rmse"]) >= 3
    assert data["sigma_ol"][0] == pytest.approx(1e-3) and data["sigma_ol"][-1] == pytest.approx(10.0)
    assert all(np.isfinite(data[k]) and data[k] > 0 for k in keys)
    # a large sigma_ol leaves the tuned feedback almost alone: the plain u-AIC's RMSE
    assert data["tracking_rmse"][-1] == pytest.approx(data["uaic_tracking_rmse"], rel=0.05)


def test_disturbance_json_contract(tmp_path, capsys):
    data = _study(tmp_path, "disturbance", capsys)
    assert set(data["rows"]) == {"AIC", "u-AIC"}
    for row in data["rows"].values():
        assert set(row) == {"tracking_rmse", "overshoot_rad", "peak_torque"}
        assert all(np.isfinite(v) and v >= 0 for v in row.values())


@pytest.mark.parametrize("omega", [1.0, 2.5])
def test_feedforward_derives_the_reference_acceleration_for_any_frequency(omega):
    """q_ref'' comes from the reference's velocity, not from a hard-coded omega = 1."""
    ff = InverseDynamicsFeedforward()
    t = np.arange(200) * 1e-3
    velocity = np.zeros((len(t), 7))
    velocity[:, 0] = -0.3 * omega * np.sin(omega * t)
    acc = np.array([ff.acceleration(v) for v in velocity])
    assert np.all(acc[0] == 0.0)  # a run's first tick has no previous velocity
    want = -0.3 * omega**2 * np.cos(omega * (t[1:] - 0.5e-3))  # the backward difference's midpoint
    np.testing.assert_allclose(acc[1:, 0], want, atol=1e-6)
    ff.reset()
    assert np.all(ff.acceleration(velocity[5]) == 0.0)


def test_full_feedback_weighting_gives_f_star_plus_f_ol():
    """Gains and f_ol doubled at sigma_ol = sigma_u: the mode of u is the plain f* plus f_ol."""
    f_ol = np.linspace(-1.0, 1.0, 7)
    plain = make_controller("uaic", "panda")
    doubled = make_controller(
        "uaic-ff",
        "panda",
        feedforward=(lambda *a: 2.0 * f_ol, 1.0),
        **{key: 2.0 * np.asarray(value) for key, value in plain.gains.items()},
    )
    q = np.asarray(TRACKING_BASE_POSE, float)
    goal = q + 0.05
    for c in (plain, doubled):
        c.reset(q)
    np.testing.assert_allclose(doubled.step(q, 0 * q, goal, 0 * q), plain.step(q, 0 * q, goal, 0 * q) + f_ol)
