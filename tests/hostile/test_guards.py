"""Class 5, the controllers' guards, and class 7, messages that name the right thing.

Generated precision scales, joints and learn_precision values end in a clear error (the gates
unchanged) or leave every joint observable; a NaN reading is refused before any tick; a
full-covariance sensor works with observable() and exclude(). A spec or preset that is a
folder, a device or not UTF-8 is named as such."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import factorgraph_ai as fgai
from factorgraph_ai.models import Sensor, make_controller

from .common import EXAMPLES, count, one_line_error, run_cli

CAMERA = Sensor.planar_camera(lengths=(1.0446, 1.0111), variance=4e-6)
SCALES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1.0, 0.5, -1e-9, 1 + 1e-9, [0.0, 1.0], [1.0, 0.0], [0.5, np.nan]]),
)
JOINTS = st.one_of(st.none(), st.integers(-3, 3), st.booleans(), st.sampled_from([1.0, "0"]))


def _running(name: str):
    c = make_controller(name, "arm2dof", sensors=[CAMERA])
    c.reset(np.array([0.3, 0.4]), np.zeros(2))
    c.read(camera=np.array([0.5, 1.5]))
    c.step(np.array([0.3, 0.4]), np.zeros(2), np.array([0.5, 0.5]))
    return c


@EXAMPLES
@given(st.sampled_from(["aic", "uaic"]), st.sampled_from(["encoder", "camera"]), SCALES, JOINTS)
def test_a_precision_scale_is_refused_or_keeps_every_joint_observable(name, sensor, scale, joint):
    c = _running(name)
    before = (c.gate_encoder.copy(), c.gate_sensors.copy())
    try:
        c.set_precision_scale(sensor, scale, joint)
    except fgai.ModelError as exc:
        assert str(exc)
        np.testing.assert_array_equal(c.gate_encoder, before[0])
        np.testing.assert_array_equal(c.gate_sensors, before[1])
        count("controller guards", "refused, gates unchanged")
        return
    if np.any(np.asarray(scale) == 0):  # a sensor left out: only where the others still see
        assert c.observable().all()
    assert np.all((0 <= c.gate_encoder) & (c.gate_encoder <= 1))
    assert np.all((0 <= c.gate_sensors) & (c.gate_sensors <= 1))
    count("controller guards", "accepted, in [0, 1]")


@EXAMPLES
@given(st.sampled_from(["aic", "uaic"]), JOINTS)
def test_exclude_takes_only_real_joints(name, joint):
    c = _running(name)
    before = c.gate_encoder.copy()
    try:
        c.exclude("encoder", joint=joint)
    except fgai.ModelError:
        np.testing.assert_array_equal(c.gate_encoder, before)
        count("controller guards", "refused, gates unchanged")
        return
    assert c.observable().all()  # the camera sees what the encoders no longer do
    if joint is None:
        assert np.all(c.gate_encoder == 0)
    else:
        assert isinstance(joint, int) and not isinstance(joint, bool) and 0 <= joint < 2
        assert c.gate_encoder[joint] == 0 and c.gate_encoder[1 - joint] == 1
    count("controller guards", "accepted, as asked")


@EXAMPLES
@given(
    st.one_of(
        st.just({}), st.just(True), st.just(False), st.none(), st.text(max_size=3), st.integers(), st.floats()
    )
)
def test_learn_precision_is_a_switch_or_a_dict(option):
    try:
        c = make_controller("aic", "arm2dof", learn_precision=option)
    except fgai.ModelError as exc:
        assert "learn_precision" in str(exc)
        assert not any(option is x for x in (True, False, None)) and not isinstance(option, dict)
        count("controller guards", "refused")
        return
    assert (c._learners is not None) == (option is True or isinstance(option, dict))
    count("controller guards", "accepted as meant")


@EXAMPLES
@given(st.sampled_from([np.nan, np.inf, -np.inf]), st.integers(0, 1))
def test_a_non_finite_reading_is_refused_before_the_tick(bad, where):
    c = _running("uaic")
    z = c.z.copy()
    reading = np.array([0.5, 1.5])
    reading[where] = bad
    with pytest.raises(fgai.DataError, match="camera"):
        c.read(camera=reading)
    np.testing.assert_array_equal(c.z, z)
    count("controller guards", "refused before the tick")


def test_a_full_covariance_sensor_supports_observable_and_exclude():
    full = Sensor.affine("pos", np.eye(2), variance=np.array([[1e-4, 2e-5], [2e-5, 1e-4]]))
    c = make_controller("uaic", "arm2dof", sensors=[full])
    c.reset(np.zeros(2), np.zeros(2))
    assert c.observable().all()
    c.exclude("encoder")  # the full-covariance sensor still sees both joints
    assert c.observable().all()
    with pytest.raises(fgai.ModelError, match="loses the position"):
        c.exclude("pos")


@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_a_spec_that_is_not_a_text_file_is_named_as_such(tmp_path, command):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes("plant = 'caf\u00e9'".encode("latin-1"))
    cases = [(str(tmp_path), "is a folder"), ("/dev/zero", "not a regular file"), (str(bad), "not UTF-8")]
    for path, words in cases:
        code, _, err = run_cli([command, path, "--scheduler", "inline", "--out", str(tmp_path / "o")])
        assert code == 2 and one_line_error(err, path, words), err
    count("messages", "spec kind named")


def test_a_preset_file_that_is_a_folder_is_named_as_such(tmp_path):
    code, _, err = run_cli(["table1", "--trials", "1", "--no-progress", "--config", str(tmp_path)])
    assert code == 2 and one_line_error(err, "is a folder"), err


def test_a_nan_fault_size_names_the_size_not_y_q():
    from factorgraph_ai.sims.faults.spec import Fault, FaultError, check_fault

    with pytest.raises(FaultError, match="size"):
        check_fault(Fault("encoder", 1, "bias", 2.0, float("nan")), {"encoder": 2}, 2, 6.0)
