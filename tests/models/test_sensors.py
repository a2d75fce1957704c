"""Extra sensors on the AIC and the u-AIC: the unchanged tick, the chain rule, redundancy."""

import numpy as np
import pytest

from factorgraph_ai.models import ObservabilityError, Sensor, SensorError, make_controller
from factorgraph_ai.sims.arm2dof.plant import Arm2DofParams
from factorgraph_ai.sims.faults import calibrated_options

P = Arm2DofParams()
CAMERA = Sensor.planar_camera((P.L1, P.L2), variance=4e-6)
Q0 = np.array([[-np.pi / 2, 0.4], [-1.0, -0.7]])
GOAL = np.array([[0.2, 0.3], [0.5, -0.2]])


def _pair(name, **options):
    options = dict(calibrated_options("AIC" if name == "aic" else "u-AIC"), **options)
    return make_controller(name, "arm2dof", sensors=[CAMERA], **options), make_controller(
        name, "arm2dof", **options
    )


def _ticks(controllers, ticks=30, seed=0):
    rng = np.random.default_rng(seed)
    for c in controllers:
        c.reset(Q0)
    for _ in range(ticks):
        y = Q0 + 1e-3 * rng.standard_normal(Q0.shape)
        dy = 1e-3 * rng.standard_normal(Q0.shape)
        out = []
        for c in controllers:
            if c.bank is not None:
                c.read(camera=CAMERA.mean(y))
            out.append(c.step(y, dy, GOAL))
    return out


@pytest.mark.parametrize("name, variant", [("aic", None), ("uaic", "matlab"), ("uaic", "paper")])
def test_a_camera_gated_out_leaves_the_tick_exactly_as_it_was(name, variant):
    with_camera, without = _pair(name, **({} if variant is None else {"variant": variant}))
    with_camera.reset(Q0)
    with_camera.gate_sensors[:] = 0.0
    rng = np.random.default_rng(1)
    without.reset(Q0)
    for _ in range(30):
        y, dy = Q0 + 1e-3 * rng.standard_normal(Q0.shape), 1e-3 * rng.standard_normal(Q0.shape)
        with_camera.read(camera=CAMERA.mean(y))
        u1, u0 = with_camera.step(y, dy, GOAL), without.step(y, dy, GOAL)
    assert np.array_equal(u1, u0) and np.array_equal(with_camera.z, without.z)


def test_the_aic_camera_terms_are_the_paper_chain_rule():
    """Reference by hand (tests only): mu -= dt kappa_mu J' Pi_c (h(mu) - y_c) and
    u -= dt kappa_a J' Pi_c (y_c - h(mu)) on top of the encoder-only tick."""
    with_camera, without = _pair("aic")
    for c in (with_camera, without):
        c.reset(Q0)
    y, dy = Q0 + 0.01, np.zeros_like(Q0)
    y_c = CAMERA.mean(Q0) + 0.003
    with_camera.read(camera=y_c)
    u1, u0 = with_camera.step(y, dy, GOAL), without.step(y, dy, GOAL)
    jac = CAMERA.jacobian(Q0)
    err = np.einsum("bdn,bd->bn", jac, (y_c - CAMERA.mean(Q0)) / 4e-6)
    s = with_camera.settings
    dt, kappa_mu, kappa_a = s.dt, s.kappa_mu, s.kappa_a
    np.testing.assert_allclose(with_camera.mu - without.mu, dt * kappa_mu * err, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(u1 - u0, -dt * kappa_a * err, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("name", ["aic", "uaic"])
def test_position_stays_observable_with_either_the_encoders_or_the_camera_out(name):
    c, _ = _pair(name)
    c.reset(Q0)
    c.exclude("encoder")  # the camera alone: q2 != 0, so the arm is not stretched
    assert c.observable().all()
    with pytest.raises(ObservabilityError, match="loses the position"):
        c.exclude("camera")
    c.gate_encoder[:] = 1.0
    c.exclude("camera")
    assert c.observable().all()


def test_a_stretched_arm_is_not_observable_from_the_camera_alone():
    c, _ = _pair("uaic")
    c.reset(np.array([-np.pi / 2, 0.0]))
    with pytest.raises(ObservabilityError, match="joint"):
        c.exclude("encoder")
    assert c.gate_encoder.min() == 1.0  # the gates were left as they were


def test_bad_sensor_inputs_say_what_to_do():
    c, plain = _pair("aic")
    c.reset(Q0)
    with pytest.raises(SensorError, match="no reading for sensor 'camera'"):
        c.step(Q0, 0 * Q0, GOAL)
    with pytest.raises(SensorError, match="camera"):
        c.read(lidar=Q0)
    with pytest.raises(SensorError, match="sensors="):
        plain.read(camera=Q0)
    with pytest.raises(SensorError, match="encoder"):
        c.exclude("lidar")
    with pytest.raises(SensorError, match="unique"):
        make_controller("aic", "arm2dof", sensors=[CAMERA, CAMERA])
    with pytest.raises(SensorError, match="identifiers"):
        make_controller("aic", "arm2dof", sensors=[Sensor.affine("q1+q2", np.ones((1, 2)), 1.0)])


def test_an_affine_sensor_needs_a_matrix_that_fits():
    with pytest.raises(SensorError, match="2 joints"):
        make_controller("aic", "arm2dof", sensors=[Sensor.affine("sum", np.ones((1, 3)), 1.0)])
    c = make_controller("uaic", "arm2dof", sensors=[Sensor.affine("sum", np.ones((1, 2)), 1e-6)])
    c.reset(Q0)
    c.read(sum=Q0.sum(axis=1, keepdims=True))
    c.step(Q0, 0 * Q0, GOAL)
    assert c.sensor_residuals()["sum"].shape == (2,)
