"""The Panda as a fault rig: a batch of MuJoCo Pandas (gravity compensated, as the robot's
torque interface is), the flange camera, and the paper's Panda tunings calibrated as the
2-DOF ones are (every variance and rate times s = 1e-6, so the sensor variances are the
sensors' noise variances and the ticks are the paper's)."""

from __future__ import annotations

from typing import Any

import numpy as np

from factorgraph_ai.models import make_controller

from ..mujoco_health import CHECK_EVERY, check_torque
from ..panda.model import load_panda
from ..panda.sim import PandaSim
from ..plant import MujocoPort
from ..run_scope import scoped_settings
from .setup import AUTHORS_CAMERA_HALF_WIDTH, CAMERA_STD, CONTROLLER_NAMES, UAIC_VARIANT, Rig, check_camera
from .site_camera import site_camera

SCALE = 1e-6
#: the start pose of the paper's Panda experiments (rad)
POSE = np.array([0.5, 0.1, 0.0, -1.501, 0.0, 1.8675, 0.0])


class PandaBatch:
    """B Pandas stepped side by side, a :class:`~factorgraph_ai.sims.plant.Plant`: ``q``, ``dq``
    [B, 7], ``sense()``, ``step(u, blocked)`` (no trial can be blocked: the Panda's obstacle is
    a body), ``time``, ``contacts()``, ``check_health()``.

    Each Panda ticks through its MuJoCo port (``PandaSim.port()``: views of its joints' memory
    and ``mj_step``), the numbers ``PandaSim.sense`` and ``step`` give: the readings add each
    sim's own noise, drawn :data:`NOISE_CHUNK` ticks at a time from its generator
    (``sensor_noise``: the same stream tick by tick), MuJoCo clamps the command to the torque
    limits (its ctrlrange, ``step``'s clip), the torque is checked once per tick for the batch
    and the sims' health every ``CHECK_EVERY`` ticks, as ``PandaSim.step`` does."""

    #: ticks of sensor noise drawn at once per sim
    NOISE_CHUNK = 1024

    def __init__(self, batch: int, seed: int, noise_q: np.ndarray) -> None:
        panda = load_panda()
        self.sims = [
            PandaSim(panda, noise_q=noise_q, noise_dq=noise_q, seed=seed * 1000 + b) for b in range(batch)
        ]
        for sim in self.sims:
            sim.reset(POSE)
        self.ports = [_port_of(sim) for sim in self.sims]
        self.batch, self.dt, self.source = batch, self.sims[0].dt, panda.source
        self.ticks = 0
        self._noise = np.empty((0, batch, 2, len(POSE)))
        self._q: np.ndarray | None = None
        self._dq: np.ndarray | None = None

    @property
    def q(self) -> np.ndarray:
        """[B, 7], read from MuJoCo once per tick (a step changes it; callers copy to keep it)."""
        if self._q is None:
            self._q = np.stack([port.qpos for port in self.ports])
        return self._q

    @property
    def dq(self) -> np.ndarray:
        if self._dq is None:
            self._dq = np.stack([port.qvel for port in self.ports])
        return self._dq

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        k = self.ticks % self.NOISE_CHUNK
        if k == 0:  # the next chunk of every sim's noise (drawn from its own generator)
            self._noise = np.stack([sim.sensor_noise(self.NOISE_CHUNK) for sim in self.sims], axis=1)
        noise = self._noise[k]
        return self.q + noise[:, 0], self.dq + noise[:, 1]

    def step(self, u: np.ndarray, blocked: Any = None) -> None:
        if blocked is not None and np.any(blocked):
            raise ValueError("the Panda cannot be blocked: place an obstacle with set_obstacle()")
        u = np.asarray(u, dtype=float)
        check_torque(u, self.source, self.ticks * self.dt)  # the one finiteness check per tick
        for port, tau in zip(self.ports, u):
            port.ctrl[:] = tau
            port.advance()
        self._q = self._dq = None
        self.ticks += 1
        if not self.ticks % CHECK_EVERY:
            self.check_health()

    @property
    def time(self) -> float:
        return self.ticks * self.dt

    def contacts(self) -> np.ndarray:
        return np.array([sim.contacts() for sim in self.sims])

    def check_health(self) -> None:
        for sim in self.sims:
            sim.check_health()


def _options(kind: str) -> dict:
    from factorgraph_ai.models import load_preset

    preset = load_preset("AIC" if kind == "AIC" else "UAIC", "paper-panda")
    keys = (
        ("sigma_y0", "sigma_y1", "sigma_mu0", "sigma_mu1")
        if kind == "AIC"
        else ("sigma_y0", "sigma_y1", "sigma_x0", "sigma_x1")
    )
    rates = ("kappa_mu", "kappa_a") if kind == "AIC" else ("kappa_mu",)
    return {k: np.asarray(preset[k]) * SCALE for k in keys + rates}


def panda_rig(camera: str = "planar") -> Rig:
    """The Panda rig; ``camera``: ``"planar"`` (the present one: the flange's 3-D position,
    Gaussian 2 mm) or ``"authors"`` (the same position with uniform +-1 cm noise)."""
    check_camera(camera)
    panda = load_panda()
    std = CAMERA_STD if camera == "planar" else AUTHORS_CAMERA_HALF_WIDTH / np.sqrt(3.0)
    flange = site_camera(panda, "flange", variance=std**2)
    variance = np.asarray(make_controller("uaic", "panda").sigma["sigma_y0"]) * SCALE
    noise = np.sqrt(variance)  # each joint's noise, as its (calibrated) sensor variance says

    def plants(batch: int, seed: int, dt: float) -> PandaBatch:
        return PandaBatch(batch, seed, noise)

    def controllers(kind: str, variant: str) -> Any:
        options = _options(kind)
        if kind == "u-AIC":
            options["variant"] = variant
        options.update(scoped_settings(CONTROLLER_NAMES[kind]))  # fgai faults --set / --config
        return make_controller(CONTROLLER_NAMES[kind], "panda", sensors=[flange], **options)

    camera_noise = "gaussian" if camera == "planar" else "uniform"
    return Rig(7, flange, noise, float(std), plants, controllers, camera_noise, "trapezoid", "panda")


__all__ = ["panda_rig", "PandaBatch", "POSE", "UAIC_VARIANT"]


def _port_of(sim: PandaSim) -> MujocoPort:
    """A sim's MuJoCo port (the batch steps through it)."""
    port = sim.port()
    if port is None:
        raise ValueError("the Panda's joints must have contiguous MuJoCo addresses (PandaSim.port())")
    return port
