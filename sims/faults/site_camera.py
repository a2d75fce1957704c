"""A camera on a MuJoCo robot: the world position of a site (the Panda's flange) as a sensor
p(y | q) = N(x_site(q), Sigma), its mean from ``mujoco.mj_kinematics`` and its Jacobian from
``mujoco.mj_jacSite``, one batch row at a time, on a private MjData (the simulation's is
never touched)."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai.models import Sensor, SensorError


class _SiteKinematics:
    """q [..., n] -> site position [..., 3] and its Jacobian [..., 3, n]."""

    def __init__(self, model: mujoco.MjModel, site: int, qpos_adr: np.ndarray, dof_adr: np.ndarray) -> None:
        self.model, self.site = model, site
        self.data = mujoco.MjData(model)
        self.qpos_adr, self.dof_adr = np.asarray(qpos_adr), np.asarray(dof_adr)
        self._jacp = np.zeros((3, model.nv))

    def _place(self, q: np.ndarray) -> None:
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)

    def position(self, q: np.ndarray) -> np.ndarray:
        rows = np.reshape(q, (-1, q.shape[-1]))
        out = np.empty((rows.shape[0], 3))
        for b, row in enumerate(rows):
            self._place(row)
            out[b] = self.data.site_xpos[self.site]
        return out.reshape(q.shape[:-1] + (3,))

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        rows = np.reshape(q, (-1, q.shape[-1]))
        out = np.empty((rows.shape[0], 3, rows.shape[1]))
        for b, row in enumerate(rows):
            self._place(row)
            mujoco.mj_comPos(self.model, self.data)  # mj_jacSite measures from the subtree's centre of mass
            mujoco.mj_jacSite(self.model, self.data, self._jacp, None, self.site)
            out[b] = self._jacp[:, self.dof_adr]
        return out.reshape(q.shape[:-1] + (3, q.shape[-1]))


def site_camera(panda, site: str = "flange", variance: ArrayLike = 4e-6, name: str = "camera") -> Sensor:
    """A camera measuring ``site``'s world position on a loaded robot (``load_panda()``)."""
    model = panda.model
    site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if site_id < 0:
        sites = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
        raise SensorError(f"no site named {site!r} in {panda.source}; its sites: {sites}")
    kin = _SiteKinematics(model, site_id, panda.qpos_adr, panda.dof_adr)
    return Sensor.nonlinear(name, kin.position, kin.jacobian, 3, variance)
