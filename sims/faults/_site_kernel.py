"""A site's world position and its Jacobian along a chain of hinge joints, for many rows of q
at once: ``KINEMATICS`` compiled by numba (:func:`factorgraph_ai.kernels.jit`), None with
``FACTORGRAPH_AI_KERNEL=numpy`` (or no numba), when :func:`kinematics_numpy`, its numpy twin,
runs instead.

The chain is MuJoCo's own arithmetic (``mj_kinematics``): per body from the root, its frame
x_pos = R_parent body_pos + x_pos_parent, x_quat = x_quat_parent body_quat, then per hinge
the axis and anchor in the world, the rotation q - qpos0 about the axis and the off-centre
correction, the quaternion normalised; the site at R_body site_pos + x_pos. The Jacobian's
column of joint j is axis_j x (site - anchor_j), which ``mj_jacSite`` forms through the
subtree's centre of mass (the same vector, rounded differently: the two agree to ~1e-16 m).

Chain arrays, L bodies: ``pos`` [L, 3], ``quat`` [L, 4], ``joint`` [L] (the column of q that
drives the body's hinge, -1: no joint), ``axis``, ``anchor`` [L, 3] (the hinge's axis and
position in the body frame), ``qpos0`` [L]; ``site`` [3], the site in the last body's frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from factorgraph_ai import kernels

__all__ = ["KINEMATICS", "kinematics_numpy", "available"]

_COMPILED = kernels.jit()  # None: FACTORGRAPH_AI_KERNEL=numpy, or no numba
_JIT: Callable = _COMPILED if _COMPILED is not None else (lambda f: f)

#: MuJoCo's mjMINVAL: a quaternion within it of unit norm is left as it is
MINVAL = 1e-15


@_JIT
def _rotate(v0: float, v1: float, v2: float, w: float, x: float, y: float, z: float) -> tuple:
    """mju_rotVecQuat: v rotated by the quaternion (zero and identity shortcuts as MuJoCo's)."""
    if v0 == 0.0 and v1 == 0.0 and v2 == 0.0:
        return 0.0, 0.0, 0.0
    if w == 1.0 and x == 0.0 and y == 0.0 and z == 0.0:
        return v0, v1, v2
    t0 = w * v0 + y * v2 - z * v1
    t1 = w * v1 + z * v0 - x * v2
    t2 = w * v2 + x * v1 - y * v0
    return v0 + 2.0 * (y * t2 - z * t1), v1 + 2.0 * (z * t0 - x * t2), v2 + 2.0 * (x * t1 - y * t0)


@_JIT
def _multiply(
    a0: float, a1: float, a2: float, a3: float, b0: float, b1: float, b2: float, b3: float
) -> tuple:
    """mju_mulQuat: a b."""
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


@_JIT
def _normalise(w: float, x: float, y: float, z: float) -> tuple:
    """mju_normalize4."""
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if norm < MINVAL:
        return 1.0, 0.0, 0.0, 0.0
    if abs(norm - 1.0) > MINVAL:
        return w / norm, x / norm, y / norm, z / norm
    return w, x, y, z


@_JIT
def _matrix(w: float, x: float, y: float, z: float) -> tuple:
    """mju_quat2Mat (row-major, 9 entries)."""
    if w == 1.0 and x == 0.0 and y == 0.0 and z == 0.0:
        return 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    q00, q01, q02, q03 = w * w, w * x, w * y, w * z
    q11, q12, q13, q22, q23, q33 = x * x, x * y, x * z, y * y, y * z, z * z
    return (
        q00 + q11 - q22 - q33, 2.0 * (q12 - q03), 2.0 * (q13 + q02),
        2.0 * (q12 + q03), q00 - q11 + q22 - q33, 2.0 * (q23 - q01),
        2.0 * (q13 - q02), 2.0 * (q23 + q01), q00 - q11 - q22 + q33,
    )  # fmt: skip


@_JIT
def _place(m: tuple, v0: float, v1: float, v2: float, o0: float, o1: float, o2: float) -> tuple:
    """m v + o (mju_mulMatVec3, then mju_addTo3)."""
    return (
        (m[0] * v0 + m[1] * v1 + m[2] * v2) + o0,
        (m[3] * v0 + m[4] * v1 + m[5] * v2) + o1,
        (m[6] * v0 + m[7] * v1 + m[8] * v2) + o2,
    )


@_JIT
def _one_row(q, pos, quat, joint, axis, anchor, qpos0, site, out_p, out_j, axes, anchors) -> None:  # type: ignore[no-untyped-def]
    """One row: the site's position into out_p [3], the Jacobian into out_j [3, n] (``axes``,
    ``anchors`` [L, 3]: each hinge's world axis and anchor, scratch)."""
    px, py, pz = pos[0, 0], pos[0, 1], pos[0, 2]  # the chain's root hangs from the world
    w, x, y, z = quat[0, 0], quat[0, 1], quat[0, 2], quat[0, 3]
    m = _matrix(1.0, 0.0, 0.0, 0.0)
    for b in range(pos.shape[0]):
        if b > 0:
            px, py, pz = _place(m, pos[b, 0], pos[b, 1], pos[b, 2], px, py, pz)
            w, x, y, z = _multiply(w, x, y, z, quat[b, 0], quat[b, 1], quat[b, 2], quat[b, 3])
        if joint[b] >= 0:  # mj_kinematics' hinge: world axis and anchor, rotation, off-centre fix
            a0, a1, a2 = _rotate(axis[b, 0], axis[b, 1], axis[b, 2], w, x, y, z)
            c0, c1, c2 = _rotate(anchor[b, 0], anchor[b, 1], anchor[b, 2], w, x, y, z)
            c0, c1, c2 = c0 + px, c1 + py, c2 + pz
            angle = q[joint[b]] - qpos0[b]
            lw, lx, ly, lz = 1.0, 0.0, 0.0, 0.0
            if angle != 0.0:
                s = math.sin(angle * 0.5)
                lw, lx, ly, lz = math.cos(angle * 0.5), axis[b, 0] * s, axis[b, 1] * s, axis[b, 2] * s
            w, x, y, z = _multiply(w, x, y, z, lw, lx, ly, lz)
            v0, v1, v2 = _rotate(anchor[b, 0], anchor[b, 1], anchor[b, 2], w, x, y, z)
            px, py, pz = c0 - v0, c1 - v1, c2 - v2
            axes[b, 0], axes[b, 1], axes[b, 2] = a0, a1, a2
            anchors[b, 0], anchors[b, 1], anchors[b, 2] = c0, c1, c2
        w, x, y, z = _normalise(w, x, y, z)
        m = _matrix(w, x, y, z)
    out_p[0], out_p[1], out_p[2] = _place(m, site[0], site[1], site[2], px, py, pz)
    out_j[:, :] = 0.0
    for b in range(pos.shape[0]):
        j = joint[b]
        if j >= 0:
            d0, d1, d2 = out_p[0] - anchors[b, 0], out_p[1] - anchors[b, 1], out_p[2] - anchors[b, 2]
            out_j[0, j] = axes[b, 1] * d2 - axes[b, 2] * d1
            out_j[1, j] = axes[b, 2] * d0 - axes[b, 0] * d2
            out_j[2, j] = axes[b, 0] * d1 - axes[b, 1] * d0


@_JIT
def _rows(q, pos, quat, joint, axis, anchor, qpos0, site, out_p, out_j) -> None:  # type: ignore[no-untyped-def]
    """Every row of q [R, n]: positions into out_p [R, 3], Jacobians into out_j [R, 3, n]."""
    axes, anchors = np.zeros((pos.shape[0], 3)), np.zeros((pos.shape[0], 3))
    for r in range(q.shape[0]):
        _one_row(q[r], pos, quat, joint, axis, anchor, qpos0, site, out_p[r], out_j[r], axes, anchors)


def _rotate_rows(v: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """mju_rotVecQuat of one vector v [3] by quaternions [R, 4] (its shortcuts, per row)."""
    if not np.any(v):
        return np.zeros(quat.shape[:1] + (3,))
    w, x, y, z = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    t0 = w * v[0] + y * v[2] - z * v[1]
    t1 = w * v[1] + z * v[0] - x * v[2]
    t2 = w * v[2] + x * v[1] - y * v[0]
    out = np.stack(
        [v[0] + 2.0 * (y * t2 - z * t1), v[1] + 2.0 * (z * t0 - x * t2), v[2] + 2.0 * (x * t1 - y * t0)], -1
    )
    out[(w == 1.0) & (x == 0.0) & (y == 0.0) & (z == 0.0)] = v
    return out


def _multiply_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """mju_mulQuat, [R, 4] by [R, 4] or [4]."""
    a0, a1, a2, a3 = (a[:, i] for i in range(4))
    b0, b1, b2, b3 = (b[..., i] for i in range(4))
    return np.stack(
        [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ],
        -1,
    )


def _normalise_rows(quat: np.ndarray) -> np.ndarray:
    """mju_normalize4, [R, 4]."""
    w, x, y, z = (quat[:, i] for i in range(4))
    norm = np.sqrt(w * w + x * x + y * y + z * z)
    out = np.where((np.abs(norm - 1.0) > MINVAL)[:, None], quat / norm[:, None], quat)
    out[norm < MINVAL] = (1.0, 0.0, 0.0, 0.0)
    return out


def _matrix_rows(quat: np.ndarray) -> np.ndarray:
    """mju_quat2Mat, [R, 4] -> [R, 9] (row-major)."""
    w, x, y, z = (quat[:, i] for i in range(4))
    q00, q01, q02, q03 = w * w, w * x, w * y, w * z
    q11, q12, q13, q22, q23, q33 = x * x, x * y, x * z, y * y, y * z, z * z
    out = np.stack(
        [q00 + q11 - q22 - q33, 2.0 * (q12 - q03), 2.0 * (q13 + q02),
         2.0 * (q12 + q03), q00 - q11 + q22 - q33, 2.0 * (q23 - q01),
         2.0 * (q13 - q02), 2.0 * (q23 + q01), q00 - q11 - q22 + q33],
        -1,
    )  # fmt: skip
    out[(w == 1.0) & (x == 0.0) & (y == 0.0) & (z == 0.0)] = np.eye(3).ravel()
    return out


def _place_rows(mat: np.ndarray, v: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """mat v + origin per row ([R, 9], [3], [R, 3])."""
    return np.stack(
        [
            (mat[:, 3 * i] * v[0] + mat[:, 3 * i + 1] * v[1] + mat[:, 3 * i + 2] * v[2]) + origin[:, i]
            for i in range(3)
        ],
        -1,
    )


def kinematics_numpy(q, pos, quat, joint, axis, anchor, qpos0, site, out_p, out_j) -> None:  # type: ignore[no-untyped-def]
    """The numpy twin of ``KINEMATICS``: the same steps in the same order, every row at once."""
    R = q.shape[0]
    x_pos, x_quat = np.tile(pos[0], (R, 1)), np.tile(quat[0], (R, 1))
    mat = np.zeros((R, 9))
    hinges = []
    for b in range(pos.shape[0]):
        if b > 0:
            x_pos, x_quat = _place_rows(mat, pos[b], x_pos), _multiply_rows(x_quat, quat[b])
        if joint[b] >= 0:
            axis_w = _rotate_rows(axis[b], x_quat)
            anchor_w = _rotate_rows(anchor[b], x_quat) + x_pos
            angle = q[:, joint[b]] - qpos0[b]
            s = np.sin(angle * 0.5)
            local = np.stack([np.cos(angle * 0.5), axis[b, 0] * s, axis[b, 1] * s, axis[b, 2] * s], -1)
            local[angle == 0.0] = (1.0, 0.0, 0.0, 0.0)
            x_quat = _multiply_rows(x_quat, local)
            x_pos = anchor_w - _rotate_rows(anchor[b], x_quat)
            hinges.append((joint[b], axis_w, anchor_w))
        x_quat = _normalise_rows(x_quat)
        mat = _matrix_rows(x_quat)
    out_p[:] = _place_rows(mat, site, x_pos)
    out_j[:] = 0.0
    for j, axis_w, anchor_w in hinges:
        d = out_p - anchor_w
        out_j[:, 0, j] = axis_w[:, 1] * d[:, 2] - axis_w[:, 2] * d[:, 1]
        out_j[:, 1, j] = axis_w[:, 2] * d[:, 0] - axis_w[:, 0] * d[:, 2]
        out_j[:, 2, j] = axis_w[:, 0] * d[:, 1] - axis_w[:, 1] * d[:, 0]


#: the compiled kernel (None: the numpy twin runs)
KINEMATICS = _rows if _COMPILED is not None else None


def available() -> bool:
    """Whether the compiled kinematics are in use."""
    return KINEMATICS is not None
