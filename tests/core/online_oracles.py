"""Oracles for the online tests, written here from the textbook equations: a Kalman filter,
a Rauch-Tung-Striebel smoother and a dense batch least-squares solve of a whole track."""

import numpy as np

import factorgraph_ai as fgai


def cv_problem(n: int, seed: int = 0, dt: float = 0.1):
    """A 4-D constant-velocity track with 2-D position sensing and full Q and R."""
    f = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    c = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    q = 0.1 * np.array(
        [
            [dt**3 / 3, 0, dt**2 / 2, 0],
            [0, dt**3 / 3, 0, dt**2 / 2],
            [dt**2 / 2, 0, dt, 0],
            [0, dt**2 / 2, 0, dt],
        ]
    )
    r = np.array([[0.05, 0.01], [0.01, 0.08]])
    rng = np.random.default_rng(seed)
    ys = np.cumsum(rng.normal(scale=0.1, size=(n, 2)), axis=0) + rng.normal(scale=0.2, size=(n, 2))
    return f, c, q, r, np.zeros(4), np.eye(4), ys


def linear_template(f, c, q, r, control=None):
    """x = F x_prev (+ G u with u a given input), y = C x."""
    nx, ny = f.shape[0], c.shape[0]
    step = fgai.FactorGraph("linear step")
    xp, x = step.latent("x_prev", nx), step.latent("x", nx)
    y = step.observed("y", ny)
    mean = f @ xp
    if control is not None:
        u = step.given("u", control.shape[1])
        mean = mean + control @ u
    step.gaussian(x, mean=mean, covariance=q, name="dynamics")
    step.gaussian(y, mean=c @ x, covariance=r, name="sensor")
    return step


def kalman(f, c, q, r, m0, p0, ys, us=None, control=None):
    """Filtered means [n, nx] and covariances [n, nx, nx]; the prior is on the first state."""
    n, nx = len(ys), f.shape[0]
    means, covs, preds = np.zeros((n, nx)), np.zeros((n, nx, nx)), []
    m, p = m0, p0
    for t in range(n):
        if t:
            m = f @ m + (control @ us[t] if control is not None else 0.0)
            p = f @ p @ f.T + q
        preds.append((m, p))
        gain = p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
        m, p = m + gain @ (ys[t] - c @ m), (np.eye(nx) - gain @ c) @ p
        p = 0.5 * (p + p.T)
        means[t], covs[t] = m, p
    return means, covs, preds


def rts(f, means, covs, preds):
    """Rauch-Tung-Striebel smoothed means and covariances from a Kalman filter's output."""
    sm, sp = means.copy(), covs.copy()
    for t in range(len(means) - 2, -1, -1):
        pm, pp = preds[t + 1]
        gain = covs[t] @ f.T @ np.linalg.inv(pp)
        sm[t] = means[t] + gain @ (sm[t + 1] - pm)
        sp[t] = covs[t] + gain @ (sp[t + 1] - pp) @ gain.T
    return sm, sp


def batch_least_squares(n, nx, factors):
    """Mean [n, nx] and marginal covariances of a dense least-squares problem over n states.

    ``factors``: (ticks, A, b, covariance) with residual A @ concat(x[ticks]) - b."""
    h, g = np.zeros((n * nx, n * nx)), np.zeros(n * nx)
    for ticks, a, b, cov in factors:
        cols = np.concatenate([np.arange(t * nx, (t + 1) * nx) for t in ticks])
        info = np.linalg.inv(cov)
        h[np.ix_(cols, cols)] += a.T @ info @ a
        g[cols] += a.T @ info @ b
    cov = np.linalg.inv(h)
    mean = cov @ g
    blocks = np.stack([cov[t * nx : (t + 1) * nx, t * nx : (t + 1) * nx] for t in range(n)])
    return mean.reshape(n, nx), blocks


def chain_factors(f, c, q, r, m0, p0, ys):
    """The batch factors of a linear track (prior on x0, dynamics, sensors)."""
    nx = f.shape[0]
    out = [((0,), np.eye(nx), m0, p0)]
    for t in range(len(ys)):
        if t:
            out.append(((t - 1, t), np.hstack([-f, np.eye(nx)]), np.zeros(nx), q))
        out.append(((t,), c, ys[t], r))
    return out
