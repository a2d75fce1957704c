"""Tracking a target online: a range-bearing fixed-lag smoother, one tick at a time, beside
GTSAM's IncrementalFixedLagSmoother on the same measurements.

One step of the template (compiled once, slid along time):

 x_prev -- dynamics -- x -- range_bearing -- y        (x = [px, py, vx, vy])

Old ticks are marginalised into a Gaussian prior on the window, so every tick costs the
same; the newest state and the window behind it (lag ticks) are read after each update.
"""

import numpy as np

import factorgraph_ai as fgai

DT, LAG = 0.1, 10
LANDMARK = np.array([2.0, 6.0])
F = np.array([[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0], [0, 0, 0, 1.0]])
Q = 0.1 * np.array(
    [[DT**3 / 3, 0, DT**2 / 2, 0], [0, DT**3 / 3, 0, DT**2 / 2], [DT**2 / 2, 0, DT, 0], [0, DT**2 / 2, 0, DT]]
)
R = np.diag([0.05**2, 0.02**2])


def range_bearing(x):
    d = LANDMARK - x[..., :2]
    return np.stack([np.hypot(d[..., 0], d[..., 1]), np.arctan2(d[..., 1], d[..., 0])], axis=-1)


def range_bearing_jacobian(x):
    d = LANDMARK - x[..., :2]
    rho2 = d[..., 0] ** 2 + d[..., 1] ** 2
    jac = np.zeros(x.shape[:-1] + (2, 4))
    jac[..., 0, 0], jac[..., 0, 1] = -d[..., 0] / np.sqrt(rho2), -d[..., 1] / np.sqrt(rho2)
    jac[..., 1, 0], jac[..., 1, 1] = d[..., 1] / rho2, -d[..., 0] / rho2
    return jac


def template() -> fgai.FactorGraph:
    step = fgai.FactorGraph("range-bearing step")
    x_prev, x = step.latent("x_prev", 4), step.latent("x", 4)
    y = step.observed("y", 2)
    step.gaussian(x, mean=F @ x_prev, covariance=Q, name="dynamics")
    sensor = fgai.Nonlinear(range_bearing, [x], jacobian=range_bearing_jacobian, name="h")
    step.gaussian(y, mean=sensor, covariance=R, name="range_bearing")
    return step


def measurements(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.array([0.0, 0.0, 1.0, 0.5])
    ys = []
    for _ in range(n):
        ys.append(range_bearing(x) + rng.multivariate_normal(np.zeros(2), R))
        x = F @ x + rng.multivariate_normal(np.zeros(4), Q)
    return np.array(ys)


def gtsam_track(ys: np.ndarray, m0: np.ndarray, p0: np.ndarray) -> np.ndarray:
    """The same track through GTSAM's IncrementalFixedLagSmoother (iSAM2 iterated each tick)."""
    import gtsam

    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(0.0)
    params.relinearizeSkip = 1
    smoother = gtsam.IncrementalFixedLagSmoother(float(LAG), params)
    newest, guess = [], m0
    for t, y in enumerate(ys):
        graph = gtsam.NonlinearFactorGraph()
        if t == 0:
            graph.add(gtsam.PriorFactorVector(0, m0, gtsam.noiseModel.Gaussian.Covariance(p0)))
        else:
            graph.add(gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(Q), [t - 1, t], _dynamics))
        graph.add(gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(R), [t], _sensor(y)))
        values = gtsam.Values()
        values.insert(t, guess)
        smoother.update(graph, values, {t: float(t)})
        for _ in range(6):  # iSAM2 takes one Gauss-Newton step per update
            smoother.update()
        newest.append(smoother.calculateEstimate().atVector(t))
        guess = F @ newest[-1]
    return np.array(newest)


def _dynamics(this, values, jacobians):
    a, b = values.atVector(this.keys()[0]), values.atVector(this.keys()[1])
    if jacobians is not None:
        jacobians[0], jacobians[1] = -F, np.eye(4)
    return b - F @ a


def _sensor(y):
    def error(this, values, jacobians):
        x = values.atVector(this.keys()[0])
        if jacobians is not None:
            jacobians[0] = range_bearing_jacobian(x)
        return range_bearing(x) - y

    return error


def main(n: int = 200) -> dict:
    ys = measurements(n)
    m0, p0 = np.array([0.0, 0.0, 1.0, 0.5]), np.diag([0.1, 0.1, 0.2, 0.2])
    sm = fgai.FixedLagSmoother(template(), carry={"x_prev": "x"}, prior={"x": (m0, p0)}, lag=LAG)
    newest = []
    for y in ys:
        sm.update({"y": y})
        newest.append(sm.mean("x"))
    window = np.array([sm.mean("x", lag=k) for k in range(LAG + 1)])
    spread = np.sqrt(np.diag(sm.covariance("x")))
    diff = float(np.max(np.abs(np.array(newest) - gtsam_track(ys, m0, p0))))
    print(f"{n} ticks, lag {LAG}: newest x = {np.round(newest[-1], 3)}, std {np.round(spread, 3)}")
    print(f"GTSAM's IncrementalFixedLagSmoother agrees to {diff:.1e}")
    return {"newest": np.array(newest), "window": window, "gtsam_diff": diff}


if __name__ == "__main__":
    main()
