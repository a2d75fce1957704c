"""Issue 20: goal schedules, parity residuals, the supervisor's counting, the per-tick rule's
false-alarm rate on healthy runs, the authors' camera."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from factorgraph_ai import ModelError
from factorgraph_ai.sims.faults import Fault, Scenario, run_batch
from factorgraph_ai.sims.faults.counting import counts
from factorgraph_ai.sims.faults.goals import Reference, Step, make_schedule
from factorgraph_ai.sims.faults.parity import Parity, encoder_residual
from factorgraph_ai.sims.faults.rules import moving_alarm, rule_window
from factorgraph_ai.sims.faults.setup import arm_3d_camera, arm_camera, arm_rig, camera_reading
from factorgraph_ai.sims.faults.supervisor import Supervisor

# -- counting -------------------------------------------------------------------------------------


@st.composite
def supervisors(draw):
    """A supervisor's end state with arbitrary (consistent-typed) records for B rows."""
    B = draw(st.integers(1, 12))
    ints = st.lists(st.integers(-1, 2), min_size=B, max_size=B)
    times = st.lists(st.one_of(st.just(np.nan), st.floats(0.0, 3.0)), min_size=B, max_size=B)
    onset = np.array(draw(st.lists(st.one_of(st.just(np.inf), st.floats(0.1, 2.0)), min_size=B, max_size=B)))
    sup = Supervisor(onset, 2)
    sup.ticks = 100
    sup.alarm_ticks = np.array(draw(st.lists(st.integers(0, 100), min_size=B, max_size=B)))
    sup.ticks_after = np.array(draw(st.lists(st.integers(0, 100), min_size=B, max_size=B)))
    sup.alarm_ticks_after = np.minimum(sup.ticks_after, sup.alarm_ticks)
    sup.on_at_onset = np.array(draw(st.lists(st.booleans(), min_size=B, max_size=B)))
    sup.detected_at = np.array(draw(times))
    sup.isolated_at = np.array(draw(times))
    sup.blamed, sup.excluded = np.array(draw(ints)), np.array(draw(ints))
    sup.blamed_rule = np.where(
        sup.blamed >= 0, np.array(draw(st.lists(st.integers(0, 2), min_size=B, max_size=B))), -1
    )
    sup.excluded_at = np.array(draw(times))
    truth = np.where(
        np.isfinite(onset), np.array(draw(st.lists(st.integers(0, 2), min_size=B, max_size=B))), -1
    )
    return sup, truth, onset


@settings(max_examples=200, deadline=None)
@given(supervisors())
def test_isolated_never_exceeds_detected_nor_detected_injected(case):
    sup, truth, onset = case
    c = counts(sup, truth, onset)
    assert 0 <= c["isolated"] <= c["detected"] <= c["injected"] == int(np.sum(truth >= 0))
    assert sum(c["isolated_by"].values()) == c["isolated"]
    assert np.all(c["_isolated"] <= c["_detected"])
    healthy_exclusions = int(np.sum((truth < 0) & (sup.excluded >= 0)))
    assert c["wrong_exclusions"] >= healthy_exclusions  # on a healthy row every exclusion is wrong


def test_an_alarm_raised_before_the_onset_is_not_a_detection():
    # the old bug: a blame from before the onset was credited as an isolation
    sup = Supervisor(np.array([1.0]), 2)
    sup.ticks, sup.alarm_ticks, sup.ticks_after = 10, np.array([10]), np.array([5])
    sup.alarm_ticks_after = np.array([5])
    sup.detected_at[0] = np.nan  # its only rising edge came before the onset
    sup.on_at_onset[0] = True
    sup.blamed[0], sup.blamed_rule[0], sup.isolated_at[0] = 0, 2, 0.5
    c = counts(sup, np.array([0]), np.array([1.0]))
    assert c["isolated"] == 0
    # a healthy row that keeps its alarm on as much: the fault row adds no alarm time
    two = Supervisor(np.array([1.0, np.inf]), 2)
    two.ticks, two.alarm_ticks, two.ticks_after = 10, np.array([10, 10]), np.array([5, 0])
    two.alarm_ticks_after, two.on_at_onset = np.array([5, 0]), np.array([True, False])
    assert counts(two, np.array([0, -1]), np.array([1.0, np.inf]))["detected"] == 0


# -- parity ---------------------------------------------------------------------------------------


def test_encoder_parity_is_the_hand_computed_difference():
    rng = np.random.default_rng(1)
    h, T, n = 1e-3, 60, 2
    y_q, y_dq = rng.normal(size=(T, n)), rng.normal(size=(T, n))
    left = encoder_residual(y_q, y_dq, h, 5, "left")
    trap = encoder_residual(y_q, y_dq, h, 5, "trapezoid")
    k = 17
    assert left[k] == pytest.approx(y_q[k] - y_q[k - 5] - h * y_dq[k - 5 : k].sum(axis=0))
    by_hand = y_q[k] - y_q[k - 5] - h * (0.5 * y_dq[k - 5] + y_dq[k - 4 : k].sum(axis=0) + 0.5 * y_dq[k])
    assert trap[k] == pytest.approx(by_hand)
    assert np.isnan(left[4]).all()
    # the running version (Parity.push) gives the same numbers, whitened by 2 s^2 + h^2 s^2 W
    camera = arm_camera()
    parity = Parity(camera, n, h, 1e-3, 4e-6, rate=1.0, windows=(5,), camera_window=3)
    y_c = rng.normal(size=(T, 2))
    for i in range(T):
        ratio = parity.push(y_q[i : i + 1], y_dq[i : i + 1], y_c[i : i + 1])
    var = 2e-6 + h**2 * 1e-6 * 5
    assert ratio.encoder[0] == pytest.approx(left[-1] ** 2 / var / parity.threshold_b)
    assert parity.threshold_b == pytest.approx(chi2.isf(1.0 * h / (n + 1), 1))
    # camera vs kinematics: the mean of the last 3 y_c - FK(y_q), whitened by (S_c + J S_q J') / 3
    r = np.mean(y_c[-3:] - camera.mean(y_q[-3:]), axis=0)
    J = camera.jacobian(y_q[-1])
    cov = (4e-6 * np.eye(2) + 1e-6 * J @ J.T) / 3
    assert ratio.camera[0] == pytest.approx(r @ np.linalg.solve(cov, r) / parity.threshold_a)


def test_encoder_parity_is_noise_alone_on_an_euler_integrated_motion():
    h, T = 1e-3, 400
    t = np.arange(T) * h
    dq = np.stack([np.sin(7 * t), 3 * t], -1)
    q = np.vstack([np.zeros((1, 2)), np.cumsum(h * dq, axis=0)[:-1]])  # q_{k+1} = q_k + h q'_k
    assert np.nanmax(np.abs(encoder_residual(q, dq, h, 50, "left"))) < 1e-12


# -- goal schedules -------------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(st.floats(0.05, 5.0), st.floats(0.0, 1.0))
def test_the_minimum_jerk_reference_starts_and_ends_at_rest(duration, x):
    ref, q0, goal = Reference(duration), np.array([-1.0, 0.5]), np.array([0.3, -0.2])
    p0, v0 = ref.at(0.0, q0, goal)
    p1, v1 = ref.at(duration, q0, goal)
    assert np.allclose(p0, q0) and np.allclose(v0, 0) and np.allclose(p1, goal) and np.allclose(v1, 0)
    t, dt = x * duration, 1e-6 * duration
    p, v = ref.at(t, q0, goal)
    lo, hi = ref.at(max(t - dt, 0.0), q0, goal)[0], ref.at(min(t + dt, duration), q0, goal)[0]
    slope = (hi - lo) / (min(t + dt, duration) - max(t - dt, 0.0))
    assert np.allclose(v, slope, atol=1e-4 * np.abs(goal - q0).max() / duration)
    assert np.all(np.abs(p - q0) <= np.abs(goal - q0) + 1e-12)  # no overshoot


def test_bad_schedules_and_rules_are_named():
    assert isinstance(make_schedule("step"), Step)
    assert make_schedule("reference", "panda").duration == 2.0
    with pytest.raises(ModelError, match="goal schedule 'ramp'"):
        make_schedule("ramp")
    with pytest.raises(ModelError, match="duration"):
        Reference(0.0)
    with pytest.raises(ModelError, match="residual rule 'median'"):
        rule_window("median")
    with pytest.raises(ModelError, match="confirmation time"):
        run_batch("u-AIC", [Scenario((0.0, 0.0))], T=0.1, confirm=-1.0)
    with pytest.raises(ModelError, match="camera 'lidar'"):
        arm_rig(camera="lidar")


# -- the per-tick rule on healthy runs ------------------------------------------------------------


@pytest.mark.parametrize("schedule", [Step(), Reference(1.0)], ids=["still", "reference"])
def test_the_per_tick_rule_keeps_its_false_alarm_rate_on_healthy_runs(schedule):
    """The u-AIC's per-tick chi-square statistics on healthy runs, held still (goal = start)
    or tracking a reference: re-thresholded at a high stated rate (so exceedances can be
    counted), they exceed no more often than the per-tick probability they were set for. The
    parity residuals keep their rate too."""
    start = (-np.pi / 2, 0.0)
    goal = start if isinstance(schedule, Step) else (-1.0, 0.6)
    rows, rate, dt = 6, 30.0, 1e-3
    r = run_batch("u-AIC", [Scenario(goal)] * rows, T=1.5, recovery="none", record=True, window=1,
                  schedule=schedule, rate=rate)  # fmt: skip
    stats = r.traces["stats"][200:]
    dims = np.asarray(r.threshold.dims)
    alarm = moving_alarm(stats, dims, 1, rate, dt)
    per_statistic = stats > chi2.isf(rate * dt / dims.size, dims)
    assert per_statistic.mean() <= rate * dt / dims.size
    assert alarm.mean() <= rate * dt  # the union bound over the statistics


def test_the_parity_checks_keep_their_false_alarm_rate_on_healthy_readings():
    """Healthy readings of an Euler-integrated moving arm: each parity statistic exceeds its
    threshold at about the per-tick probability it was set for (a high rate, to count)."""
    rng = np.random.default_rng(5)
    h, T, rows, rate, std = 1e-3, 3000, 40, 50.0, 1e-3
    t = np.arange(T) * h
    dq = np.stack([np.cos(3 * t), -0.5 * np.sin(2 * t)], -1)
    q = np.vstack([np.zeros((1, 2)), np.cumsum(h * dq, axis=0)[:-1]]) + [-1.0, 0.6]
    camera = arm_camera()
    parity = Parity(camera, 2, h, std, 4e-6, rate=rate, windows=(50, 500))
    p = rate * h / 5
    enc = cam = 0
    for k in range(T):
        y_q = q[k] + std * rng.standard_normal((rows, 2))
        y_dq = dq[k] + std * rng.standard_normal((rows, 2))
        y_c = camera.mean(np.tile(q[k], (rows, 1))) + 2e-3 * rng.standard_normal((rows, 2))
        ratio = parity.push(y_q, y_dq, y_c)
        if k >= 500:
            enc += int(np.sum(ratio.encoder > 1.0))  # the larger of the two windows per joint
            cam += int(np.sum(ratio.camera > 1.0))
    ticks = (T - 500) * rows
    assert enc / (2 * ticks) < 2 * 1.3 * p  # two windows per joint, each at p
    assert 0.5 * p < cam / ticks < 1.5 * p


def test_the_authors_camera_is_3d_with_uniform_centimetre_noise():
    rig = arm_rig(camera="authors")
    assert rig.camera.dim == 3 and rig.camera_noise == "uniform"
    q = np.tile([-1.0, 0.6], (2000, 1))
    y = camera_reading(rig, q, np.random.default_rng(0))
    err = y - arm_3d_camera().mean(q)
    assert np.abs(err).max() <= 0.01 and np.abs(err).max() > 0.0099
    assert np.allclose(err.var(axis=0), 0.01**2 / 3, rtol=0.1)
    assert np.allclose(arm_3d_camera().mean(q)[:, :2], arm_camera().mean(q))
    # the camera-drops-to-0 fault on it, isolated by the camera/kinematics parity
    fault = Fault("camera", kind="dropout", at=0.6)
    r = run_batch("u-AIC", [Scenario((-1.0, 0.6), faults=(fault,))], rig, T=1.2, schedule=Reference(1.0))
    assert r.candidates[r.blamed[0]] == ("camera", None) and r.supervisor.blamed_rule[0] == 1
    assert r.excluded[0] == 2


def test_a_camera_left_out_on_r_a_goes_back_in_when_r_b_names_an_encoder():
    from factorgraph_ai.sims.faults.parity import ParityAlarm

    sup = Supervisor(np.array([1.0]), 2, confirm=0.2)
    quiet, none = np.zeros((1, 2)), np.full(1, -1)
    for k in range(60):  # r_A alarms from t = 1.0 s: the camera is the candidate, confirmed at 1.2 s
        t = 1.0 + 0.01 * k
        encoder = quiet.copy() if t < 1.25 else np.array([[2.0, 0.0]])  # r_B on joint 1 from 1.25 s
        sup.alarms_from(np.zeros((1, 3)), t)
        sup.parity_from(ParityAlarm(encoder, np.array([3.0])))
        sup.candidates_from(none, np.zeros(1, bool), t)
        if sup.to_revise()[0]:
            sup.revised[0], sup.excluded[0] = sup.excluded[0], -1
        if sup.to_exclude()[0]:
            sup.excluded[0], sup.excluded_at[0] = sup.candidate[0], t
        if t == pytest.approx(1.2):
            assert sup.excluded[0] == 2  # the camera, on r_A alone
    assert sup.excluded[0] == 0 and sup.revised[0] == 2  # r_B confirmed at 1.45 s: encoder 1 out
    assert sup.blamed[0] == 0 and sup.blamed_rule[0] == 0
    assert counts(sup, np.array([0]), np.array([1.0]))["wrong_exclusions"] == 1
