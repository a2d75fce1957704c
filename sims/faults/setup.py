"""The fault-tolerant set-up of the 2-DOF arm: joint encoders plus a camera on the end effector,
and the Table I controllers with their sensor variances equal to the sensors' noise.

The paper's 2-DOF tuning uses unit variances with readings whose noise is 1e-3 rad: a whitened
residual would then mean nothing. Scaling every variance by s and every rate by s leaves the
ticks the same (the gradient scales by 1/s, the rate by s), so :func:`fault_controller` keeps
the Table I dynamics while the sensor variance is the encoders' real noise variance (s = 1e-6):
the residuals are calibrated without any tuning.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from factorgraph_ai import ModelError
from factorgraph_ai.models import ENCODER, Sensor, make_controller

from ..arm2dof.plant import Arm2DofParams
from ..run_scope import scoped_settings

#: the plant's encoder noise (rad) and the camera's (m): 1 mrad and 2 mm
ENCODER_STD = 1e-3
CAMERA_STD = 2e-3
#: the registry names of the two controllers, by the rows' titles
CONTROLLER_NAMES = {"AIC": "aic", "u-AIC": "uaic"}


def arm_camera(params: Arm2DofParams | None = None, std: float = CAMERA_STD) -> Sensor:
    """The camera: the end effector's planar position, link lengths from the authors' arm."""
    p = params or Arm2DofParams()
    return Sensor.planar_camera((p.L1, p.L2), variance=std**2)


def calibrated_options(kind: str, scale: float = ENCODER_STD**2) -> dict[str, Any]:
    """The Table I preset with every variance and rate times ``scale`` (the same ticks)."""
    if kind == "AIC":
        sig = {k: scale for k in ("sigma_y0", "sigma_y1", "sigma_mu0", "sigma_mu1")}
        return dict(sig, kappa_mu=200.0 * scale, kappa_a=500.0 * scale)
    sig = {k: scale for k in ("sigma_y0", "sigma_y1", "sigma_x0", "sigma_x1")}
    return dict(sig, kappa_mu=200.0 * scale)


#: the u-AIC's prediction: the paper's x_hat = [mu + dt mu', mu'] (variant "paper"). The
#: authors' MATLAB script predicts x_hat = mu_{k-1}, which lags a moving arm by about half a
#: tick's travel, so its residuals are not those of an unbiased belief (see docs/faults.md).
UAIC_VARIANT = "paper"


def fault_controller(kind: str, camera: Sensor | None = None, variant: str = UAIC_VARIANT) -> Any:
    """An AIC or u-AIC ("AIC" / "u-AIC") from the registry, calibrated, with the camera."""
    options = calibrated_options(kind)
    if kind == "u-AIC":
        options["variant"] = variant
    options.update(scoped_settings(CONTROLLER_NAMES[kind]))  # fgai faults --set / --config
    return make_controller(CONTROLLER_NAMES[kind], "arm2dof", sensors=[camera or arm_camera()], **options)


#: the cameras a rig can have: the present planar one (2-D, Gaussian 2 mm) and the authors'
#: (ECC 2021): the 3-D flange position through forward kinematics with uniform +-1 cm noise
CAMERAS = ("planar", "authors")
#: the authors' camera noise: uniform on [-1 cm, +1 cm] per axis (variance a^2 / 3)
AUTHORS_CAMERA_HALF_WIDTH = 0.01


@dataclass(frozen=True)
class Rig:
    """What a fault run needs of a robot: its joints, its camera and the noise of each sensor,
    a batch of plants ``make_plant(batch, seed, dt)`` (with ``q``, ``dq``, ``sense()``,
    ``step(u, blocked)``) and the calibrated controllers ``make_controller(kind, variant)``;
    how its camera's noise is drawn (``"gaussian"`` with ``camera_std``, or ``"uniform"`` on
    +-``camera_std`` x sqrt 3) and how its position integrates velocity (parity.py)."""

    n_joints: int
    camera: Sensor
    encoder_std: float | np.ndarray
    camera_std: float
    make_plant: Callable[[int, int, float], Any]
    make_controller: Callable[[str, str], Any]
    camera_noise: str = "gaussian"
    velocity_sum: str = "left"
    robot: str = "arm"

    @property
    def camera_variance(self) -> float:
        return float(self.camera_std**2)


def check_camera(camera: str) -> None:
    if camera not in CAMERAS:
        raise ModelError(f"unknown camera '{camera}'; choose from {', '.join(CAMERAS)}")


def arm_3d_camera(params: Arm2DofParams | None = None, variance: float = 1.0) -> Sensor:
    """The authors' camera on the planar arm: the flange's 3-D position [x, y, 0] (the arm's
    plane is z = 0, so the third coordinate carries noise only)."""
    planar = arm_camera(params, 1.0)

    def position(q: np.ndarray) -> np.ndarray:
        xy = planar.mean(q)
        return np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1)

    def jacobian(q: np.ndarray) -> np.ndarray:
        jac = np.asarray(planar.jacobian(q))
        return np.concatenate([jac, np.zeros(jac.shape[:-2] + (1, jac.shape[-1]))], axis=-2)

    return Sensor.nonlinear("camera", position, jacobian, 3, variance)


def arm_rig(plant: str = "analytic", camera: str = "planar") -> Rig:
    """The 2-DOF arm (analytic or MuJoCo plant) with its encoders and a camera (CAMERAS)."""
    from ..arm2dof.simulate import make_plant

    check_camera(camera)
    if camera == "planar":
        sensor, std, noise = arm_camera(), CAMERA_STD, "gaussian"
    else:
        std = AUTHORS_CAMERA_HALF_WIDTH / np.sqrt(3.0)
        sensor, noise = arm_3d_camera(variance=std**2), "uniform"

    def plants(batch: int, seed: int, dt: float) -> Any:
        return make_plant(plant, batch, dt=dt, noise_std=ENCODER_STD, seed=seed)

    def controllers(kind: str, variant: str) -> Any:
        return fault_controller(kind, sensor, variant)

    velocity_sum = "left" if plant == "analytic" else "trapezoid"  # explicit Euler, or MuJoCo's
    return Rig(2, sensor, ENCODER_STD, float(std), plants, controllers, noise, velocity_sum)


def candidates(n_joints: int, extra: tuple[str, ...]) -> list[tuple[str, int | None]]:
    """What isolation can blame: each joint's encoder (0-based joint), then each extra sensor."""
    return [(ENCODER, j) for j in range(n_joints)] + [(name, None) for name in extra]


def label(candidate: tuple[str, int | None]) -> str:
    sensor, joint = candidate
    return sensor if joint is None else f"{sensor} joint {joint + 1}"


def statistic_dims(n_joints: int, camera: Sensor) -> list[int]:
    return [1] * n_joints + [camera.dim]


def camera_reading(rig: Rig, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The camera's reading of the true q: its mean plus Gaussian or uniform noise (Rig)."""
    return rig.camera.mean(q) + camera_noise(rig, q.shape[:-1] + (rig.camera.dim,), rng)


def camera_noise(rig: Rig, shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """One tick's camera noise of ``shape``: Gaussian with ``camera_std``, or uniform (Rig)."""
    if rig.camera_noise == "uniform":
        half = rig.camera_std * np.sqrt(3.0)
        return rng.uniform(-half, half, shape)
    return rig.camera_std * rng.standard_normal(shape)
