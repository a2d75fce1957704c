"""A camera on a MuJoCo robot: the world position of a site (the Panda's flange) as a sensor
p(y | q) = N(x_site(q), Sigma). Its mean and Jacobian come from the chain of hinges from the
world to the site, computed with MuJoCo's own arithmetic (``mj_kinematics``) for every batch
row at once by a compiled kernel (_site_kernel.py); a chain with other joints runs
``mujoco.mj_kinematics`` and ``mujoco.mj_jacSite`` one row at a time on a private MjData
(the simulation's is never touched)."""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai.models import Sensor, SensorError

from . import _site_kernel


class _MujocoKinematics:
    """q [..., n] -> site position [..., 3] and its Jacobian [..., 3, n], from MuJoCo itself
    (``mj_kinematics``, ``mj_jacSite``) one row at a time: the reference the chain is checked
    against, and the path of a model whose chain holds other joints than hinges."""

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


def hinge_chain(model: mujoco.MjModel, site: int, qpos_adr: np.ndarray, dof_adr: np.ndarray) -> tuple | None:
    """The chain of bodies from the world to ``site``'s body as _site_kernel's arrays, or None
    when a body on it has another joint than one hinge driven by a column of q (then MuJoCo's
    own kinematics run)."""
    chain, body = [], int(model.site_bodyid[site])
    while body > 0:
        chain.append(body)
        body = int(model.body_parentid[body])
    chain.reverse()
    if not chain or int(model.body_parentid[chain[0]]) != 0:
        return None
    column = {int(a): k for k, a in enumerate(qpos_adr)}
    joint = np.full(len(chain), -1, dtype=np.int64)
    axis, anchor, qpos0 = np.zeros((len(chain), 3)), np.zeros((len(chain), 3)), np.zeros(len(chain))
    for i, b in enumerate(chain):
        count, first = int(model.body_jntnum[b]), int(model.body_jntadr[b])
        if count == 0:
            continue
        adr = int(model.jnt_qposadr[first])
        if count > 1 or model.jnt_type[first] != mujoco.mjtJoint.mjJNT_HINGE or adr not in column:
            return None
        if int(dof_adr[column[adr]]) != int(model.jnt_dofadr[first]):
            return None
        joint[i], axis[i], anchor[i], qpos0[i] = (
            column[adr],
            model.jnt_axis[first],
            model.jnt_pos[first],
            model.qpos0[adr],
        )
    return (
        np.array(model.body_pos[chain]), np.array(model.body_quat[chain]), joint, axis, anchor, qpos0,
        np.array(model.site_pos[site]),
    )  # fmt: skip


class _SiteKinematics:
    """q [..., n] -> site position [..., 3] and its Jacobian [..., 3, n], both from one pass of
    the compiled chain (_site_kernel.py; its numpy twin with FACTORGRAPH_AI_KERNEL=numpy) over
    every row. A tick asks for both, several times, at the same q: the last rows' answers
    are kept and given again for the same q (the same numbers, computed once)."""

    def __init__(self, chain: tuple) -> None:
        self.chain = chain
        self._q: np.ndarray | None = None
        self._p, self._j = np.empty((0, 3)), np.empty((0, 3, 0))

    def _compute(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rows = np.ascontiguousarray(np.reshape(q, (-1, q.shape[-1])), dtype=float)
        if self._q is None or self._q.shape != rows.shape or not np.array_equal(self._q, rows):
            p, j = np.empty((rows.shape[0], 3)), np.empty((rows.shape[0], 3, rows.shape[1]))
            kernel: Callable[..., None] = _site_kernel.KINEMATICS or _site_kernel.kinematics_numpy
            kernel(rows, *self.chain, p, j)
            self._q, self._p, self._j = rows.copy(), p, j
        return self._p, self._j

    def position(self, q: np.ndarray) -> np.ndarray:
        return self._compute(q)[0].reshape(q.shape[:-1] + (3,)).copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        return self._compute(q)[1].reshape(q.shape[:-1] + (3, q.shape[-1])).copy()


def site_camera(panda, site: str = "flange", variance: ArrayLike = 4e-6, name: str = "camera") -> Sensor:
    """A camera measuring ``site``'s world position on a loaded robot (``load_panda()``)."""
    model = panda.model
    site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if site_id < 0:
        sites = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
        raise SensorError(f"no site named {site!r} in {panda.source}; its sites: {sites}")
    chain = hinge_chain(model, site_id, panda.qpos_adr, panda.dof_adr)
    kin: _SiteKinematics | _MujocoKinematics = (
        _SiteKinematics(chain)
        if chain is not None
        else _MujocoKinematics(model, site_id, panda.qpos_adr, panda.dof_adr)
    )
    return Sensor.nonlinear(name, kin.position, kin.jacobian, 3, variance)
