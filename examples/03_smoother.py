"""A constant-velocity smoother over a long window, declared as families, solved sparsely.

x[0] -- dyn -- x[1] -- dyn -- ... -- x[N-1]      (a plate, t = 0..N-1)
 |              |                      |
obs            obs                    obs
 |              |                      |
y[0]           y[1]                   y[N-1]
"""

import numpy as np

import factorgraph_ai as fgai


def smoother(n: int) -> fgai.FactorGraph:
    dt = 0.1
    F = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1]], float)
    C = np.array([[1, 0, 0, 0], [0, 1, 0, 0]], float)
    g = fgai.FactorGraph("constant-velocity smoother")
    X, Y = g.latent("x", 4, count=n), g.observed("y", 2, count=n)
    g.gaussian(X[0], mean=np.zeros(4), covariance=np.eye(4), name="prior")
    g.gaussian(X[1:], mean=F @ X[:-1], covariance=0.01 * np.eye(4) + 0.001, name="dyn")
    g.gaussian(Y, mean=C @ X, covariance=[[0.04, 0.01], [0.01, 0.04]], name="obs")
    return g


def main(n: int = 10_000) -> dict:
    rng = np.random.default_rng(0)
    t = np.arange(n) * 0.1
    ys = np.stack([np.sin(0.1 * t), np.cos(0.05 * t)], axis=1) + rng.normal(0, 0.2, (n, 2))
    g = smoother(n)
    fe = g.compile()  # above the size threshold: the sparse backend
    mode = fe.mode({"y": ys})
    cov = fe.covariance({"y": ys})
    backend = "sparse" if fe.is_sparse else "dense"
    print(f"N = {n}: backend {backend}, x {mode['x'].shape}, marginals {cov['x'].shape}")
    check = fgai.gtsam_check(smoother(200), {"y": ys[:200]})
    print(f"GTSAM on the first 200 steps agrees to {check.max_mode_difference:.1e}")
    return {"mode": mode, "covariance": cov, "sparse": fe.is_sparse, "agrees": check.agrees(1e-8)}


if __name__ == "__main__":
    main()
