"""Online smoothing, one tick at a time: ``fgai.FixedLagSmoother`` against GTSAM's
IncrementalFixedLagSmoother and ISAM2 on a 4-D constant-velocity track with 2-D
observations and full Q and R (the numbers of ``fgai bench scale``).

Each tick adds one state and its measurement and reads the newest state's mean. The
toolkit and GTSAM run in this one process, one after the other, on the same data; each
tick is timed on its own, so ``growth`` (the median tick over the last 500 ticks against
the first 500) shows whether a tick's cost grows with t. GTSAM gets its linear factors as
LinearContainerFactors (C++ JacobianFactors with a zero linearisation point), so no Python
callback runs on its side. ``max_abs_diff_vs_kf`` compares the toolkit's newest mean and
covariance with a Kalman filter written here.
"""

from __future__ import annotations

import time

import numpy as np

from ._timing import write_json
from .bench_scale import problem

HELP = (
    "a fixed-lag smoother tick by tick (4-D CV track): toolkit vs GTSAM IncrementalFixedLagSmoother and ISAM2"
)
STEPS = (2_000, 20_000)
LAG = 50
EDGE = 500  # ticks at each end compared by growth


def add_arguments(parser) -> None:
    parser.add_argument("--steps", type=int, nargs="*", default=list(STEPS), help="ticks per run")
    parser.add_argument("--lag", type=int, default=LAG, help="ticks kept behind the newest")


def kalman_filter(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The textbook Kalman filter on the problem: newest means [n, 4] and covariances [n, 4, 4]."""
    f, c, q, r, m, p, ys = problem(n)
    means, covs = np.zeros((n, 4)), np.zeros((n, 4, 4))
    for t in range(n):
        if t:
            m, p = f @ m, f @ p @ f.T + q
        gain = p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
        m, p = m + gain @ (ys[t] - c @ m), (np.eye(4) - gain @ c) @ p
        means[t], covs[t] = m, p
    return means, covs


def step_template():
    import factorgraph_ai as fgai

    f, c, q, r, _, _, _ = problem(1)
    step = fgai.FactorGraph("cv step")
    xp, x = step.latent("x_prev", 4), step.latent("x", 4)
    y = step.observed("y", 2)
    step.gaussian(x, mean=f @ xp, covariance=q, name="dynamics")
    step.gaussian(y, mean=c @ x, covariance=r, name="sensor")
    return step


def run_toolkit(n: int, lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-tick seconds [n] and newest means [n, 4]."""
    import factorgraph_ai as fgai

    _, _, _, _, m0, p0, ys = problem(n)
    warm = fgai.FixedLagSmoother(step_template(), carry={"x_prev": "x"}, prior={"x": (m0, p0)}, lag=lag)
    for y in ys[:3]:  # loads the compiled kernels (numba's cache) before the clock, like an import
        warm.update({"y": y})
    sm = fgai.FixedLagSmoother(step_template(), carry={"x_prev": "x"}, prior={"x": (m0, p0)}, lag=lag)
    times, means = np.zeros(n), np.zeros((n, 4))
    clock = time.perf_counter
    for t in range(n):
        start = clock()
        sm.update({"y": ys[t]})
        means[t] = sm.mean("x")
        times[t] = clock() - start
    return times, means


def toolkit_covariances(n: int, lag: int) -> np.ndarray:
    """The newest covariance at every tick (untimed: the accuracy check)."""
    import factorgraph_ai as fgai

    _, _, _, _, m0, p0, ys = problem(n)
    sm = fgai.FixedLagSmoother(step_template(), carry={"x_prev": "x"}, prior={"x": (m0, p0)}, lag=lag)
    covs = np.zeros((n, 4, 4))
    for t in range(n):
        sm.update({"y": ys[t]})
        covs[t] = sm.covariance("x")
    return covs


def _gtsam_factors(t: int, ys: np.ndarray):
    """Tick t's factors (prior or dynamics, and the measurement) as GTSAM nonlinear factors."""
    import gtsam

    f, c, q, r, m0, p0, _ = problem(1)
    wq, wr, wp = (np.linalg.cholesky(np.linalg.inv(s)).T for s in (q, r, p0))
    unit4, unit2 = gtsam.noiseModel.Unit.Create(4), gtsam.noiseModel.Unit.Create(2)
    zero = gtsam.Values()
    zero.insert(t, np.zeros(4))
    if t:
        zero.insert(t - 1, np.zeros(4))
    graph = gtsam.NonlinearFactorGraph()
    if t == 0:
        graph.add(gtsam.LinearContainerFactor(gtsam.JacobianFactor(0, wp, wp @ m0, unit4), zero))
    else:
        link = gtsam.JacobianFactor(t, wq, t - 1, -wq @ f, np.zeros(4), unit4)
        graph.add(gtsam.LinearContainerFactor(link, zero))
    graph.add(gtsam.LinearContainerFactor(gtsam.JacobianFactor(t, wr @ c, wr @ ys[t], unit2), zero))
    return graph


def run_gtsam(n: int, lag: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Per-tick seconds and newest means of GTSAM's IncrementalFixedLagSmoother (``lag``) or
    plain ISAM2 (``lag`` None). Factors are built before the clock, as ours are compiled."""
    import gtsam

    ys = problem(n)[-1]
    factors = [_gtsam_factors(t, ys) for t in range(n)]
    isam2 = gtsam.ISAM2() if lag is None else None
    ifls = gtsam.IncrementalFixedLagSmoother(float(lag)) if lag is not None else None
    times, means = np.zeros(n), np.zeros((n, 4))
    clock, guess = time.perf_counter, np.zeros(4)
    for t in range(n):
        start = clock()
        values = gtsam.Values()
        values.insert(t, guess)
        if isam2 is not None:
            isam2.update(factors[t], values)
            guess = isam2.calculateEstimateVector(t)
        elif ifls is not None:
            ifls.update(factors[t], values, {t: float(t)})
            guess = ifls.calculateEstimateVector(t)
        times[t] = clock() - start
        means[t] = guess
    return times, means


def growth(times: np.ndarray) -> float:
    edge = min(EDGE, len(times) // 2)
    return float(np.median(times[-edge:]) / np.median(times[:edge]))


def measure(n: int, lag: int) -> dict:
    kf_means, kf_covs = kalman_filter(n)
    ours, our_means = run_toolkit(n, lag)
    ifls, ifls_means = run_gtsam(n, lag)
    isam2, _ = run_gtsam(n, None)
    diff = max(
        float(np.max(np.abs(our_means - kf_means))),
        float(np.max(np.abs(toolkit_covariances(n, lag) - kf_covs))),
    )
    return {
        "steps": n,
        "lag": lag,
        "toolkit_us_per_step": 1e6 * float(np.mean(ours)),
        "gtsam_ifls_us_per_step": 1e6 * float(np.mean(ifls)),
        "gtsam_isam2_us_per_step": 1e6 * float(np.mean(isam2)),
        "ratio": float(np.mean(ours) / np.mean(ifls)),
        "growth": growth(ours),
        "max_abs_diff_vs_kf": diff,
        "gtsam_ifls_growth": growth(ifls),
        "gtsam_isam2_growth": growth(isam2),
        "gtsam_ifls_max_abs_diff_vs_kf": float(np.max(np.abs(ifls_means - kf_means))),
    }


def run(args) -> None:
    import os

    rows = []
    print(f"{'steps':>6} {'lag':>4} {'toolkit us':>11} {'IFLS us':>9} {'ISAM2 us':>9} {'ratio':>6} "
          f"{'growth':>7} {'diff vs KF':>10}")  # fmt: skip
    for n in args.steps:
        row = measure(n, args.lag)
        rows.append(row)
        print(
            f"{n:>6} {args.lag:>4} {row['toolkit_us_per_step']:>11.1f} {row['gtsam_ifls_us_per_step']:>9.1f} "
            f"{row['gtsam_isam2_us_per_step']:>9.1f} {row['ratio']:>6.2f} {row['growth']:>7.2f} "
            f"{row['max_abs_diff_vs_kf']:>10.1e}"
        )
    load = os.getloadavg()[0]
    print(
        f"load average (1 min) {load:.2f}; ratio = toolkit / GTSAM IncrementalFixedLagSmoother, same process"
    )
    write_json(args.json, {"rows": rows, "load_average_1min": load})
