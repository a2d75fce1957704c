"""Parity residuals: consistency checks between sensors that need no controller and no model
of the motion, so they are blind to the goal (a step, a collision) and see only the sensors.

- Encoder against tachometer, per joint and window W (ticks of h s):
  r_B(k) = y_q(k) - y_q(k - W) - h sum y_qdot over the window. How the sum runs follows
  the plant's integrator: ``"left"`` (explicit Euler, q_{j+1} = q_j + h q'_j: the analytic
  arm, where r_B is noise alone) sums y_qdot(k - W) .. y_qdot(k - 1); ``"trapezoid"``
  (MuJoCo) sums y_qdot(k - W) .. y_qdot(k) with half weights at both ends. With independent
  noise (sigma_q, sigma_qdot) its variance is 2 sigma_q^2 + h^2 sigma_qdot^2 sum c_j^2.
- Camera against kinematics: r_A(k) = the mean over W_c ticks of y_c - FK(y_q), whose
  covariance is (Sigma_c + J Sigma_q J') / W_c with J the camera's Jacobian at y_q.

Each residual is whitened (r' Cov^-1 r, chi-square with 1 or d degrees of freedom when the
sensors are healthy) and held against the same chi-square rule as the free-energy residuals:
the upper quantile at p = rate x dt / K, K the parity statistics checked per tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from factorgraph_ai import ModelError
from factorgraph_ai.models import Sensor

#: the encoder/tachometer windows (ticks) and the camera/kinematics window
ENCODER_WINDOWS = (50, 500)
CAMERA_WINDOW = 50
SUMS = ("left", "trapezoid")


def velocity_weights(window: int, rule: str) -> np.ndarray:
    """c_j of h sum c_j y_qdot(k - W + j), j = 0 .. W (the last one is y_qdot(k))."""
    if rule not in SUMS:
        raise ModelError(f"unknown velocity sum '{rule}'; choose from {', '.join(SUMS)}")
    c = np.ones(window + 1)
    if rule == "left":
        c[-1] = 0.0
    else:
        c[0] = c[-1] = 0.5
    return c


def encoder_residual(y_q: np.ndarray, y_dq: np.ndarray, h: float, window: int, rule: str) -> np.ndarray:
    """r_B over a whole record ([T, ...] each): NaN where the window reaches before t = 0."""
    c = velocity_weights(window, rule)
    out = np.full(y_q.shape, np.nan)
    for k in range(window, y_q.shape[0]):
        out[k] = y_q[k] - y_q[k - window] - h * np.tensordot(c, y_dq[k - window : k + 1], axes=1)
    return out


@dataclass(frozen=True)
class ParityAlarm:
    """One tick's parity ratios (statistic / threshold; > 1 is an alarm): ``encoder`` [B, n]
    (the larger over the windows), ``camera`` [B]."""

    encoder: np.ndarray
    camera: np.ndarray


class Parity:
    """The parity residuals of a batch, tick by tick (see the module docstring)."""

    def __init__(
        self,
        camera: Sensor,
        n_joints: int,
        h: float,
        encoder_std: float | np.ndarray,
        camera_variance: float | np.ndarray,
        rate: float,
        velocity_sum: str = "left",
        windows: tuple[int, ...] = ENCODER_WINDOWS,
        camera_window: int = CAMERA_WINDOW,
    ) -> None:
        self.camera, self.n, self.h = camera, int(n_joints), float(h)
        self.windows, self.camera_window = tuple(int(w) for w in windows), int(camera_window)
        std = np.broadcast_to(np.asarray(encoder_std, dtype=float), (self.n,))
        self.weights = [velocity_weights(w, velocity_sum) for w in self.windows]
        # var r_B = 2 sigma_q^2 + h^2 sigma_qdot^2 sum c^2 (the tachometer's noise is the encoder's)
        self.var_b = np.array([2 * std**2 + self.h**2 * std**2 * np.sum(c**2) for c in self.weights])
        self.sigma_q = np.diag(std**2)
        self.sigma_c = np.diag(np.broadcast_to(np.asarray(camera_variance, float), (camera.dim,)))
        checks = self.n * len(self.windows) + 1
        p = rate * h / checks
        self.threshold_b = float(chi2.isf(p, 1))
        self.threshold_a = float(chi2.isf(p, camera.dim))
        self._ring = max(self.windows) + 2  # y_q, y_qdot and their running sum, k - W - 1 .. k
        self._hist: np.ndarray | None = None
        self._k = -1
        self._e: np.ndarray | None = None

    def as_dict(self) -> dict:
        return {
            "encoder_windows_ticks": list(self.windows),
            "camera_window_ticks": self.camera_window,
            "encoder_threshold": self.threshold_b,
            "camera_threshold": self.threshold_a,
        }

    def push(self, y_q: np.ndarray, y_dq: np.ndarray, y_c: np.ndarray) -> ParityAlarm:
        """Fold in one tick's readings ([B, n], [B, n], [B, d]); the ratios at this tick."""
        y_q, y_dq = np.asarray(y_q, dtype=float), np.asarray(y_dq, dtype=float)
        if self._hist is None:  # [ring, 3 (y_q, y_qdot, running sum of y_qdot), B, n]
            self._hist = np.zeros((self._ring, 3) + y_q.shape)
        self._k += 1
        k, L, hist = self._k, self._ring, self._hist
        total = (hist[(k - 1) % L, 2] if k else 0.0) + y_dq
        hist[k % L] = y_q, y_dq, total
        enc = np.zeros(y_q.shape)
        for w, var in zip(self.windows, self.var_b):
            if k < w:
                continue
            old = hist[(k - w) % L]
            before = hist[(k - w - 1) % L, 2] if k > w else 0.0
            if self.weights[0][-1] == 0.0:  # left: y_qdot(k - W) .. y_qdot(k - 1)
                integral = hist[(k - 1) % L, 2] - before
            else:  # trapezoid: y_qdot(k - W) .. y_qdot(k), half weights at both ends
                integral = total - before - 0.5 * (y_dq + old[1])
            r = y_q - old[0] - self.h * integral
            enc = np.maximum(enc, r**2 / var / self.threshold_b)
        return ParityAlarm(enc, self._camera_ratio(y_q, np.asarray(y_c, dtype=float)))

    def _camera_ratio(self, y_q: np.ndarray, y_c: np.ndarray) -> np.ndarray:
        """r_A: the moving mean of y_c - FK(y_q) over the camera window, whitened."""
        W = self.camera_window
        if self._e is None:  # a ring of the last W differences and their running sum
            self._e = np.zeros((W + 1,) + y_c.shape)
        k = self._k
        diff = y_c - self.camera.mean(y_q)
        self._e[W] += diff - self._e[k % W]
        self._e[k % W] = diff
        if k + 1 < W:
            return np.zeros(y_q.shape[0])
        r = self._e[W] / W
        jac = _jacobian(self.camera, y_q)
        cov = (self.sigma_c + jac @ self.sigma_q @ np.swapaxes(jac, -1, -2)) / W
        stat = np.einsum("bi,bi->b", r, np.linalg.solve(cov, r[..., None])[..., 0])
        return stat / self.threshold_a


def _jacobian(sensor: Sensor, q: np.ndarray) -> np.ndarray:
    if sensor.jacobian is not None:
        return np.asarray(sensor.jacobian(q), dtype=float)
    return np.broadcast_to(np.asarray(sensor.matrix, dtype=float), q.shape[:-1] + np.shape(sensor.matrix))
