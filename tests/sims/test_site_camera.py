"""The Panda's flange seen by a camera (mj_kinematics / mj_jacSite) as a u-AIC sensor."""

import numpy as np
import pytest

from factorgraph_ai.models import ObservabilityError, SensorError, make_controller
from factorgraph_ai.sims.faults.site_camera import site_camera
from factorgraph_ai.sims.panda.model import load_panda

POSE = np.array([0.5, 0.1, 0.0, -1.501, 0.0, 1.8675, 0.0])


@pytest.fixture(scope="module")
def panda():
    return load_panda()


def test_the_site_jacobian_is_the_derivative_of_its_position(panda):
    cam = site_camera(panda)
    q = np.stack([POSE, POSE + 0.1])
    jac = cam.jacobian(q)
    h = 1e-6
    for j in range(7):
        step = np.zeros(7)
        step[j] = h
        numeric = (cam.mean(q + step) - cam.mean(q - step)) / (2 * h)
        np.testing.assert_allclose(jac[..., j], numeric, atol=1e-7)


def test_the_u_aic_reads_the_flange_and_needs_the_encoders_for_seven_joints(panda):
    cam = site_camera(panda)
    uaic = make_controller("uaic", "panda", sensors=[cam])
    uaic.reset(POSE)
    uaic.read(camera=cam.mean(POSE))
    uaic.step(POSE, np.zeros(7), POSE)
    assert uaic.sensor_residuals()["camera"] < 1e-6  # belief at the truth: the camera agrees
    uaic.exclude("encoder", joint=0)  # one joint: the flange's position still determines it
    with pytest.raises(ObservabilityError):
        uaic.exclude("encoder")  # three coordinates cannot determine seven joints


def test_an_unknown_site_names_the_sites(panda):
    with pytest.raises(SensorError, match="flange"):
        site_camera(panda, site="eye")
