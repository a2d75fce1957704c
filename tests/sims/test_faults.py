"""Faults: the threshold's false-alarm rate, isolation, recovery, the experiment and bad inputs."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from factorgraph_ai import ModelError
from factorgraph_ai.sims.faults import Fault, FaultError, MovingSum, Scenario, make_threshold, run_batch
from factorgraph_ai.sims.faults.cli import parse_fault
from factorgraph_ai.sims.faults.experiment import run_faults


def test_the_threshold_keeps_its_false_alarm_rate_on_healthy_noise():
    """Whitened residuals of a healthy 2-d sensor are chi-square(2) per tick; their moving sum
    must exceed the threshold at about the per-tick probability it was set for."""
    th = make_threshold(["camera"], [2], dt=1e-3, window=20, rate=2.0)  # p = 2e-3 per tick
    rng = np.random.default_rng(0)
    ticks, rows = 20000, 50
    sums = MovingSum(th.window, (rows, 1))
    exceed = 0
    for i in range(ticks):
        s = sums.push(np.sum(rng.standard_normal((rows, 1, 2)) ** 2, axis=-1))
        if i >= th.window:
            exceed += int(np.sum(s > th.values))
    rate = exceed / ((ticks - th.window) * rows)
    p = th.per_tick_probability
    assert 0.7 * p < rate < 1.3 * p
    assert th.values[0] == pytest.approx(chi2.isf(p, 40))


def test_the_threshold_rule_checks_its_inputs():
    with pytest.raises(ModelError, match="window"):
        make_threshold(["a"], [1], 1e-3, window=0)
    with pytest.raises(ModelError, match="rate"):
        make_threshold(["a"], [1], 1e-3, rate=-1.0)


SCENARIOS = [
    Scenario((0.4, -0.3)),
    Scenario((0.4, -0.3), faults=(Fault("encoder", 1, "bias", at=1.0),)),
    Scenario((0.4, -0.3), faults=(Fault("encoder", 2, "dropout", at=1.0),)),
    Scenario((0.4, -0.3), faults=(Fault("camera", kind="occlusion", at=1.0),)),
]


@pytest.fixture(scope="module")
def runs():
    # confirm=0: recovery acts on the first isolation (the default holds it for 0.2 s first,
    # during which the faulty sensor still drags the belief)
    return {
        rec: run_batch("u-AIC", SCENARIOS, T=2.5, recovery=rec, confirm=0.0) for rec in ("exclude", "none")
    }


def test_the_u_aic_detects_and_isolates_each_fault(runs):
    r = runs["exclude"]
    assert np.isnan(r.detected_at[0]) and r.blamed[0] == -1
    assert np.all((r.detected_at[1:] >= 1.0) & (r.detected_at[1:] < 1.1))
    assert r.blamed[1:].tolist() == [0, 1, 2]  # encoder joint 1, encoder joint 2, camera
    assert r.excluded[1:].tolist() == [0, 1, 2]


def test_excluding_the_isolated_sensor_recovers_the_belief(runs):
    with_recovery, without = runs["exclude"].rmse_after_onset[1:], runs["none"].rmse_after_onset[1:]
    assert np.all(with_recovery * 5 < without)


def test_precision_learning_fades_a_dropped_out_encoder():
    r = run_batch("u-AIC", SCENARIOS[2:3], T=2.0, recovery="precision-learning")
    none = run_batch("u-AIC", SCENARIOS[2:3], T=2.0, recovery="none")
    assert r.rmse_after_onset[0] * 5 < none.rmse_after_onset[0]


def test_bad_faults_are_named():
    with pytest.raises(FaultError, match=r"sensors here are \['camera', 'encoder'\]"):
        run_batch("u-AIC", [Scenario((0, 0), faults=(Fault("lidar", kind="stuck", at=1.0),))], T=2.0)
    with pytest.raises(FaultError, match="outside the run"):
        run_batch("u-AIC", [Scenario((0, 0), faults=(Fault("encoder", 1, "stuck", at=5.0),))], T=2.0)
    with pytest.raises(FaultError, match="unknown fault kind 'melt'"):
        run_batch("u-AIC", [Scenario((0, 0), faults=(Fault("encoder", 1, "melt", at=1.0),))], T=2.0)
    with pytest.raises(FaultError, match="joint=1..2"):
        run_batch("u-AIC", [Scenario((0, 0), faults=(Fault("encoder", 3, "stuck", at=1.0),))], T=2.0)
    with pytest.raises(FaultError, match="no joints"):
        run_batch("u-AIC", [Scenario((0, 0), faults=(Fault("camera", 1, "bias", at=1.0),))], T=2.0)
    with pytest.raises(ModelError, match="recovery"):
        run_batch("u-AIC", SCENARIOS[:1], T=1.0, recovery="pray")
    with pytest.raises(FaultError, match="SENSOR"):
        parse_fault("encoder:stuck")
    assert parse_fault("encoder:1:stuck:4.0") == Fault("encoder", 1, "stuck", 4.0)
    assert parse_fault("camera:bias:2:0.1") == Fault("camera", None, "bias", 2.0, 0.1)
    with pytest.raises(ModelError, match="plant"):
        run_faults(plant="moon")


def test_fgai_faults_quick_writes_the_json_and_figures(tmp_path, monkeypatch):
    from factorgraph_ai.cli import main
    from factorgraph_ai.sims import figure_style
    from factorgraph_ai.sims.faults import figures

    drawn, save = [], figures.save_figure
    monkeypatch.setattr(figures, "save_figure", lambda fig, p, **kw: drawn.append(fig) or save(fig, p, **kw))
    path = tmp_path / "faults.json"
    assert main(["faults", "--quick", "--json", str(path), "--plot", str(tmp_path / "faults.png")]) == 0
    data = json.loads(path.read_text())
    assert {"plant", "seed", "rows", "threshold", "scenarios", "seconds"} <= set(data)
    keys = {
        "false_alarms",
        "injected",
        "detected",
        "isolated",
        "detection_delay_s",
        "rmse_after_fault",
        "rmse_after_fault_no_recovery",
        "wrong_exclusions",
        "alarm_time_fraction",
        "isolated_by",
        "goal",
        "rule",
    }
    for kind in ("AIC", "u-AIC"):
        assert keys <= set(data["rows"][kind])
        assert data["rows"][kind]["goal"] == "reference" and data["rows"][kind]["rule"] == "per-tick"
    assert data["rows"]["u-AIC"]["injected"] == 15
    # the numbers as they were before the runs shared one batch (and the camera a compiled chain)
    pinned = json.loads((Path(__file__).parent / "data" / "faults_quick_reference.json").read_text())
    _assert_close(data["rows"], pinned["rows"], "rows")
    _assert_close(
        [{k: s[k] for k in ("name", "AIC", "u-AIC")} for s in data["scenarios"]], pinned["scenarios"], ""
    )
    for name in ("faults.png", "faults_delay.png", "faults_window.png"):  # --plot FILE, two beside it
        assert (tmp_path / name).stat().st_size > 0
    assert len(drawn) == 3 and [figure_style.audit(fig) for fig in drawn] == [[], [], []]


def test_a_row_that_would_lose_a_joint_is_flagged_and_stops():
    from factorgraph_ai.sims.faults.loop import _exclude
    from factorgraph_ai.sims.faults.setup import candidates, fault_controller
    from factorgraph_ai.sims.faults.supervisor import Supervisor

    c = fault_controller("u-AIC")
    c.reset(np.array([[-1.0, 0.5], [-1.0, 0.5]]))
    c.exclude("encoder", rows=np.array([0]))  # row 0 runs on the camera alone
    sup = Supervisor(np.array([1.0, 1.0]), 2)
    sup.candidate[:] = 2  # both rows: the camera
    _exclude(c, candidates(2, ("camera",)), sup, np.array([0, 1]), 1.5)
    assert sup.unobservable.tolist() == [True, False]  # row 0 would see nothing: flagged
    assert sup.excluded.tolist() == [-1, 2] and sup.excluded_at[1] == 1.5
    assert c.gate_sensors[:, 0].tolist() == [1.0, 0.0]


def test_the_u_aic_residuals_stay_within_the_chi_square_bound_when_healthy():
    """The derivation on the controller itself: a still arm, healthy noise, the paper's
    prediction; each statistic's moving sum exceeds its threshold no more often than the
    per-tick probability it was set for (a high stated rate, so that it can be counted)."""
    from factorgraph_ai.sims.faults.setup import CAMERA_STD, ENCODER_STD, arm_camera, fault_controller

    camera, rows, ticks = arm_camera(), 20, 4000
    th = make_threshold(
        ["encoder joint 1", "encoder joint 2", "camera"], [1, 1, 2], 1e-3, window=20, rate=30.0
    )
    c = fault_controller("u-AIC", camera)
    q = np.tile([-1.0, 0.6], (rows, 1))
    c.reset(q)
    rng = np.random.default_rng(3)
    sums, exceed = MovingSum(th.window, (rows, 3)), 0
    for i in range(ticks):
        c.read(camera=camera.mean(q) + CAMERA_STD * rng.standard_normal((rows, 2)))
        c.step(
            q + ENCODER_STD * rng.standard_normal((rows, 2)), ENCODER_STD * rng.standard_normal((rows, 2)), q
        )
        res = c.sensor_residuals()
        s = sums.push(np.concatenate([res["encoder"], res["camera"][:, None]], axis=1))
        if i >= 200:  # past the belief's start-up
            exceed += int(np.sum(s > th.values))
    measured = exceed / ((ticks - 200) * rows * 3)
    assert measured <= th.per_tick_probability


def test_the_panda_rig_detects_and_isolates_a_camera_bias():
    from factorgraph_ai.sims.faults.panda_rig import POSE, panda_rig

    hold = tuple(POSE)
    scenarios = [Scenario(hold), Scenario(hold, faults=(Fault("camera", kind="bias", at=0.5),))]
    r = run_batch("u-AIC", scenarios, panda_rig(), T=1.0)
    assert r.alarms[0] == 0 and np.isnan(r.detected_at[0])  # holding still: no alarm
    assert 0.5 <= r.detected_at[1] < 0.6
    assert r.candidates[r.blamed[1]] == ("camera", None)
    with pytest.raises(FaultError, match="joint=1..7"):
        run_batch(
            "u-AIC", [Scenario(hold, faults=(Fault("encoder", 8, "bias", at=0.5),))], panda_rig(), T=1.0
        )


def _assert_close(got, pinned, where: str) -> None:
    """Equal structure, every number to 1e-12 (relative), everything else equal."""
    if isinstance(pinned, dict):
        assert isinstance(got, dict) and set(got) == set(pinned), where
        for key in pinned:
            _assert_close(got[key], pinned[key], f"{where}/{key}")
    elif isinstance(pinned, list):
        assert isinstance(got, list) and len(got) == len(pinned), where
        for k, (a, b) in enumerate(zip(got, pinned)):
            _assert_close(a, b, f"{where}[{k}]")
    elif isinstance(pinned, float) and not isinstance(pinned, bool):
        assert got == pytest.approx(pinned, rel=1e-12, abs=1e-300, nan_ok=True), where
    else:
        assert got == pinned, where
