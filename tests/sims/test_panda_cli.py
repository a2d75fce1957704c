"""`fgai panda tracking | interaction | compare`: JSON shapes and the paper's Panda claims."""

import json

import pytest

from factorgraph_ai.cli import main
from factorgraph_ai.sims.panda import compare


def test_tracking_and_interaction_json(tmp_path):
    track, inter = tmp_path / "t.json", tmp_path / "i.json"
    assert main(["panda", "tracking", "--controller", "pid", "--json", str(track)]) == 0
    assert main(["panda", "interaction", "--controller", "uaic", "--json", str(inter)]) == 0
    t, i = json.loads(track.read_text()), json.loads(inter.read_text())
    assert t["controller"] == "pid" and all(
        len(t[k]) == 7 for k in ("rmse_after_4s", "peak_torque", "rms_jerk")
    )
    assert i["controller"] == "uaic"
    assert all(len(i[k]) == 7 for k in ("overshoot_rad", "peak_torque_hold", "time_at_limit_s"))


@pytest.fixture(scope="module")
def table():
    return compare()["rows"]


@pytest.mark.slow
def test_compare_rows_and_the_papers_claims(table):
    assert set(table) == {
        "aic",
        "uaic",
        "uaic-ff",
        "uaic-smooth",
        "uaic-cc",
        "uaic-horizon",
        "pid",
        "impedance",
    }
    for row in table.values():
        assert set(row) == {"tracking_rmse", "rms_jerk", "effort", "overshoot_rad", "peak_torque"}
    # the AIC does not converge to the reference; the u-AIC tracks it
    assert table["aic"]["tracking_rmse"] >= 10 * table["uaic"]["tracking_rmse"]
    # the AIC overshoots much more after the interaction
    assert table["aic"]["overshoot_rad"] >= 5 * table["uaic"]["overshoot_rad"]
    # the smoothing prior lowers the jerk; the control cost lowers the effort
    assert table["uaic-smooth"]["rms_jerk"] < table["uaic"]["rms_jerk"]
    assert table["uaic-cc"]["effort"] < table["uaic"]["effort"]


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="the paper's feed-forward prior is a precision-weighted average with f*: "
    "it scales the PID down by sigma_ol / (sigma_ol + sigma_u), which costs more than the small "
    "inverse-dynamics torque (gravity is compensated) gains",
)
def test_feedforward_lowers_tracking_rmse(table):
    assert table["uaic-ff"]["tracking_rmse"] < table["uaic"]["tracking_rmse"]


def test_collision_json_and_the_overshoot_claim(tmp_path):
    out = {}
    for name in ("aic", "uaic"):
        path = tmp_path / f"{name}.json"
        assert main(["panda", "collision", "--controller", name, "--json", str(path)]) == 0
        out[name] = json.loads(path.read_text())
        assert {"e_ss", "t_s", "overshoot_pct", "rmse_belief"} <= set(out[name])
    assert out["aic"]["overshoot_pct"] >= 5 * out["uaic"]["overshoot_pct"]
    assert out["aic"]["rmse_belief"] >= 3 * out["uaic"]["rmse_belief"]


def test_model_option_errors_clearly_offline(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MUJOCO_MENAGERIE_PATH", str(tmp_path))  # an empty folder: no menagerie here
    assert main(["panda", "tracking", "--model", "menagerie"]) == 2
    assert "built-in" in capsys.readouterr().err
    assert main(["panda", "tracking", "--model", str(tmp_path / "missing.xml")]) == 2
    assert "missing.xml" in capsys.readouterr().err
