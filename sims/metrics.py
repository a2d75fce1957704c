"""Table I metrics: e_ss, settling time t_s, overshoot os, RMSE, batched and streaming.

Definitions (reference settings, "Table I protocol"), per trial b:

- ``e_ss`` = mean over both joints of |mu_g - q(T)|, with q(T) the last sample of q.
- Overshoot and settling time are MATLAB ``stepinfo`` on joint 1 only, applied to the
  response y(t) = q1(t) - q1(0) with final value y_f = mu_g1 - q1(0) and initial value 0,
  ``SettlingTimeThreshold`` ST = 0.005:

  * overshoot = 100 * max(0, max_t s (y(t) - y_f)) / |y_f|, s = sign(y_f): the percentage
    by which the normalised response y / y_f exceeds 1, 0 when it never passes the final
    value (MATLAB: "the larger of zero and 100 x the maximum amount by which the
    normalised response exceeds 1");
  * settling time = the time after which |y(t) - y_f| <= ST |y_f| for good: the sample
    time t[k + 1] following the last sample k outside the band; t[0] if no sample is ever
    outside; "never settles" (NaN) if the last sample is outside.

- ``t_s`` = settling time - t_c (t_c = collision start, 0 without collision); a trial that
  never settles counts as T - t_c.
- ``rmse_belief`` (``rmse`` in Table I) = mean over both joints of the root mean square of
  (q - mu) over the whole run.

Which settling band. Current MATLAB documentation defines the settling time as the time
for the error |y(t) - y_final| to fall below ST x |y_final - y_init| and stay there: the
band is a fraction of the *step size*. A MathWorks answer (2014) says the same of the
implementation. Older reference pages (e.g. R2021a) say "ST of the peak value of the
error e(t)" instead.

The two differ whenever the response first moves *away* from the goal, which makes the
peak error larger than the step. On the 2-DOF arm that happens in 22 to 24 of 100 trials.
The default, ``band="step"``, follows the reference settings ("within 0.5 % of the step
size around the final value"). ``band="peak"`` gives the older definition. Its settling
times are the closer match to the paper's Table I (see docs/reproduction.md).

Both bands stream with O(B) memory. The peak band grows with the running peak error, and
that gives the final band's answer: the sample where the peak last grew lies outside the
final band, so no earlier sample can be the last one outside.

The settling instant is the first sample of the final in-band stretch. There is no
interpolation between samples; at 1 kHz the difference from an interpolated crossing is
below 1 ms.

Two ways to compute the same numbers:

- :func:`trial_metrics` on full arrays ``q``, ``mu`` [B, N, 2];
- :class:`MetricAccumulator`, fed one tick at a time by
  :func:`factorgraph_ai.sims.arm2dof.simulate` (``record=False, accumulators=...``),
  keeping O(B) numbers: q1(0), the running sum of (q - mu)^2, the running maximum of
  s (y - y_f), the time of the first sample after the last out-of-band sample, and the last q.

They agree exactly on e_ss, overshoot and settling time, and to round-off (1e-12 relative)
on the RMSE (a running sum against numpy's pairwise sum).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from . import _metrics_kernel

__all__ = [
    "SETTLING_THRESHOLD",
    "trial_metrics",
    "table_row",
    "MetricAccumulator",
    "step_response_info",
    "Metric",
    "METRICS",
]


@dataclass(frozen=True)
class Metric:
    """One metric of the vocabulary: its unit, what it measures, and older keys kept for it."""

    unit: str
    meaning: str
    aliases: tuple[str, ...] = ()


#: The metric vocabulary, one name per quantity and unit, shared by the 2-DOF arm and the Panda.
#: Aliases are keys that published JSON files keep (Table I's ``os`` and ``rmse``).
METRICS = {
    "e_ss": Metric("rad", "steady-state error: mean over joints of |q_goal - q(T)|"),
    "settling_time_s": Metric("s", "stepinfo settling time (0.5 % band) from t = 0; NaN if never settled"),
    "t_s": Metric(
        "s",
        "Table I's settling time: settling_time_s minus the collision's start t_c; T - t_c if never settled",
    ),
    "settled": Metric(
        "", "1 if the run settled within the 0.5 % band before its end, else 0 (mean: the fraction)"
    ),
    "overshoot_pct": Metric("%", "stepinfo overshoot of the most-moved joint", aliases=("os",)),
    "overshoot_rad": Metric("rad", "largest excursion past the set point after an interaction's release"),
    "rmse_belief": Metric("rad", "RMS of q - mu over the run: the belief's error", aliases=("rmse",)),
    "rmse_after_4s": Metric("rad", "RMS of q - q_ref over t >= 4 s: the tracking error the paper plots"),
    "tracking_rmse": Metric("rad", "rmse_after_4s averaged over the moving joints"),
    "peak_torque": Metric("N m", "max |commanded torque| over the run (compare: during the hold)"),
    "peak_torque_hold": Metric("N m", "max |commanded torque| from the hold's start to the release"),
    "rms_jerk": Metric("N m/s", "RMS of the commanded torque's rate (u_k - u_{k-1}) / h"),
    "effort": Metric("N^2 m^2", "mean of u^2 over ticks and joints"),
    "time_at_limit_s": Metric("s", "time the command was beyond the torque limit"),
    "contact_time_s": Metric("s", "time in contact with the obstacle"),
    "realtime_factor": Metric("", "simulated seconds per wall-clock second"),
    "false_alarms": Metric("", "alarms raised on the healthy (fault-free) runs, summed over the runs"),
    "injected": Metric("", "fault scenarios run (one fault each)"),
    "detected": Metric("", "fault scenarios with an alarm raised at or after the onset"),
    "isolated": Metric("", "fault scenarios whose faulty sensor (and joint) the reduced-model bank named"),
    "detection_delay_s": Metric(
        "s", "first alarm after the onset minus the onset, mean over detected faults"
    ),
    "rmse_after_fault": Metric(
        "rad", "RMS of q - mu from the fault's onset on, with recovery (mean over faults)"
    ),
    "rmse_after_fault_no_recovery": Metric("rad", "rmse_after_fault with the faulty sensor left in"),
    "rmse_after_fault_precision_learning": Metric("rad", "rmse_after_fault with learned sensor precisions"),
}

#: MATLAB ``stepinfo`` SettlingTimeThreshold used for Table I.
SETTLING_THRESHOLD = 0.005
#: what the threshold is a fraction of: the step size (current MATLAB, the reference
#: settings) or the peak error max |y - y_final| (MATLAB R2021a and older pages)
BANDS = ("step", "peak")

_KEYS = ("e_ss", "overshoot_pct", "settling_time_s", "t_s", "rmse_belief", "settled")


def _as_batch(x: ArrayLike, name: str, ndim: int) -> tuple[np.ndarray, bool]:
    a = np.asarray(x, dtype=float)
    if a.ndim == ndim - 1:
        return a[None], False
    if a.ndim != ndim:
        raise ValueError(f"{name} must have {ndim - 1} or {ndim} dimensions, got shape {a.shape}")
    return a, True


def _per_trial(x: ArrayLike | None, B: int, name: str, default: float = 0.0) -> np.ndarray:
    if x is None:
        return np.full(B, default)
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.size == 1:
        return np.full(B, a[0])
    if a.size != B:
        raise ValueError(f"{name} has {a.size} entries for {B} trials")
    return a


def _run_length(t: ArrayLike) -> float:
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        raise ValueError("empty time vector")
    if t.size == 1:
        raise ValueError("need at least two samples to infer the run length T; pass T=")
    return t[-1] + (t[1] - t[0])


def _check_band(band: str) -> None:
    if band not in BANDS:
        raise ValueError(f"settling band must be one of {BANDS}, got {band!r}")


def _result(batched: bool, *arrays: np.ndarray) -> dict:
    """The per-trial metrics by name (``_KEYS``, in order): arrays [B], scalars when unbatched."""
    out = dict(zip(_KEYS, arrays))
    return out if batched else {k: v[0] for k, v in out.items()}


def step_response_info(
    t: ArrayLike,
    y: ArrayLike,
    y_final: ArrayLike,
    threshold: float = SETTLING_THRESHOLD,
    band: str = "step",
) -> tuple[np.ndarray, np.ndarray]:
    """``stepinfo``-style overshoot (%) and settling time (s, NaN if never settled) of
    responses y [B, N] (initial value 0) to final values y_final [B], on times t [N].

    ``band``: the settling band is ``threshold`` times the step size |y_final| ("step") or
    times the peak error max_t |y(t) - y_final| ("peak", older MATLAB releases)."""
    _check_band(band)
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    yf = np.asarray(y_final, dtype=float)[:, None]
    step = np.abs(yf[:, 0])
    s = np.sign(yf)
    with np.errstate(divide="ignore", invalid="ignore"):
        peak = np.max(s * (y - yf), axis=1)
        overshoot = np.where(step > 0, 100.0 * np.maximum(peak, 0.0) / step, np.nan)
    err = np.abs(y - yf)
    scale = step[:, None] if band == "step" else np.max(err, axis=1, keepdims=True)
    outside = err > threshold * scale
    N = y.shape[1]
    any_out = outside.any(axis=1)
    last_out = N - 1 - np.argmax(outside[:, ::-1], axis=1)
    settle = np.where(any_out, t[np.minimum(last_out + 1, N - 1)], t[0])
    settle = np.where(any_out & (last_out == N - 1), np.nan, settle)
    return overshoot, settle


def trial_metrics(
    t: ArrayLike,
    q: ArrayLike,
    mu: ArrayLike,
    goal: ArrayLike,
    collision_start: ArrayLike | None = None,
    T: float | None = None,
    threshold: float = SETTLING_THRESHOLD,
    band: str = "step",
) -> dict:
    """Per-trial Table I metrics from full arrays.

    t [N]; q, mu [B, N, 2] (or [N, 2]); goal [B, 2] (or [2]); collision_start [B], scalar
    or None (= 0); T the run length (default t[-1] + (t[1] - t[0]), i.e. N dt).

    Returns a dict of arrays [B] (scalars for unbatched input): ``e_ss`` (rad),
    ``overshoot_pct`` (%), ``settling_time_s`` (s from t = 0, NaN if never settled),
    ``t_s`` (s, settling time - t_c, T - t_c if never settled), ``rmse_belief`` (rad) and
    ``settled`` (bool).
    """
    q, batched = _as_batch(q, "q", 3)
    mu, _ = _as_batch(mu, "mu", 3)
    goal, _ = _as_batch(goal, "goal", 2)
    t = np.asarray(t, dtype=float)
    B, N, _two = q.shape
    if mu.shape != q.shape:
        raise ValueError(f"mu has shape {mu.shape}, q has {q.shape}")
    if t.shape != (N,):
        raise ValueError(f"t has shape {t.shape} for {N} samples")
    if goal.shape != (B, 2):
        goal = np.broadcast_to(goal, (B, 2))
    tc = _per_trial(collision_start, B, "collision_start")
    T = _run_length(t) if T is None else float(T)

    e_ss = np.mean(np.abs(goal - q[:, -1, :]), axis=1)
    y = q[:, :, 0] - q[:, :1, 0]
    yf = goal[:, 0] - q[:, 0, 0]
    overshoot, settle = step_response_info(t, y, yf, threshold, band)
    settled = np.isfinite(settle)
    t_s = np.where(settled, settle - tc, T - tc)
    rmse = np.mean(np.sqrt(np.mean((q - mu) ** 2, axis=1)), axis=1)
    return _result(batched, e_ss, overshoot, settle, t_s, rmse, settled)


def table_row(metrics: dict) -> dict:
    """Means over the trials of one Table I row: e_ss, t_s, os, RMSE (and how many settled)."""
    return {
        "e_ss": float(np.mean(metrics["e_ss"])),
        "t_s": float(np.mean(metrics["t_s"])),
        "os": float(np.mean(metrics["overshoot_pct"])),
        "rmse": float(np.mean(metrics["rmse_belief"])),
        "n": int(np.size(metrics["e_ss"])),
        "n_settled": int(np.sum(metrics["settled"])),
    }


class MetricAccumulator:
    """Streaming Table I metrics with O(B) memory.

    Build it with the goals [B, 2] (or [2]), the collision starts ([B], scalar or None) and
    optionally the run length T; call :meth:`update` once per tick, in time order, with
    the tick's time t and the arrays q, dq, u, mu [B, 2] (dq and u are accepted for the
    accumulator protocol of ``simulate`` and not used); :meth:`result` returns the same
    dict as :func:`trial_metrics` on the full arrays.
    """

    def __init__(
        self,
        goal: ArrayLike,
        collision_start: ArrayLike | None = None,
        T: float | None = None,
        threshold: float = SETTLING_THRESHOLD,
        band: str = "step",
    ) -> None:
        _check_band(band)
        self.band = band
        goal, self._batched = _as_batch(goal, "goal", 2)
        self.goal = np.array(goal, dtype=float)
        self.B = self.goal.shape[0]
        self.tc = _per_trial(collision_start, self.B, "collision_start")
        self.T = None if T is None else float(T)
        self.threshold = float(threshold)
        self.n = 0
        # the first, second and latest tick's times; result() reads them only once n >= 2
        self._t0 = self._t1 = self._t_last = 0.0
        # the running state, rows of one array (the compiled update takes it whole):
        # sq (2), q_last (2), y0, yf, sign, peak, peak_error, tol, settle
        self._state = np.zeros((11, self.B))
        self._sq = self._state[0:2].T
        self._q_last = self._state[2:4].T
        self._y0, self._yf, self._sign, self._peak = self._state[4:8]
        self._peak[:] = -np.inf
        self._peak_error = self._state[8]  # running max |y - y_f|, for the "peak" band
        self._tol = self._state[9]
        self._settle = self._state[10]  # time of the first sample after the last outside one
        self._pending = np.zeros(self.B, dtype=bool)  # last sample seen was outside the band

    def update(
        self,
        t: float,
        q: ArrayLike,
        dq: ArrayLike | None = None,
        u: ArrayLike | None = None,
        mu: ArrayLike | None = None,
    ) -> None:
        """Take one tick: time t (s), q [B, 2], mu [B, 2] (dq, u unused)."""
        if mu is None:
            raise ValueError("MetricAccumulator.update needs mu (the belief) for the RMSE")
        q = np.asarray(q, dtype=float).reshape(self.B, 2)
        mu = np.asarray(mu, dtype=float).reshape(self.B, 2)
        t = float(t)
        if self.n == 0:
            self._start(t, q)
        elif self.n == 1:
            self._t1 = t
        self.n += 1
        self._t_last = t
        if _metrics_kernel.UPDATE is not None:
            _metrics_kernel.UPDATE(q, mu, self._state, self._pending, t, self.threshold, self.band == "peak")
            return
        d = q - mu
        d *= d
        self._sq += d
        self._q_last[...] = q
        y = q[:, 0] - self._y0
        err = y - self._yf
        np.maximum(self._peak, self._sign * err, out=self._peak)
        abs_err = np.abs(err)
        if self.band == "peak":
            # The band grows with the running peak error. That is exact for the final band: the
            # sample where the peak last grew is outside it, so any earlier sample is irrelevant.
            np.maximum(self._peak_error, abs_err, out=self._peak_error)
            np.multiply(self.threshold, self._peak_error, out=self._tol)
        outside = abs_err > self._tol
        # A sample inside the band right after an outside one starts the final stretch.
        start = self._pending & ~outside
        self._settle[start] = t
        self._pending[:] = outside

    def _start(self, t: float, q: np.ndarray) -> None:
        """The first tick: the step response starts from q1(0), towards y_f = mu_g1 - q1(0)."""
        self._t0 = t
        self._y0[:] = q[:, 0]
        self._yf[:] = self.goal[:, 0] - q[:, 0]
        self._sign[:] = np.sign(self._yf)
        self._tol[:] = self.threshold * np.abs(self._yf)
        self._settle[:] = t

    def result(self) -> dict:
        """Per-trial metrics (see :func:`trial_metrics`)."""
        if self.n == 0:
            raise ValueError("MetricAccumulator.result: no tick was recorded")
        if self.T is not None:
            T = self.T
        elif self.n >= 2:
            T = self._t_last + (self._t1 - self._t0)
        else:
            raise ValueError("need at least two ticks to infer the run length T; pass T=")
        step = np.abs(self._yf)
        with np.errstate(divide="ignore", invalid="ignore"):
            overshoot = np.where(step > 0, 100.0 * np.maximum(self._peak, 0.0) / step, np.nan)
        settle = np.where(self._pending, np.nan, self._settle)
        settled = ~self._pending
        t_s = np.where(settled, settle - self.tc, T - self.tc)
        rmse = np.mean(np.sqrt(self._sq / self.n), axis=1)
        e_ss = np.mean(np.abs(self.goal - self._q_last), axis=1)
        return _result(self._batched, e_ss, overshoot, settle, t_s, rmse, settled)
