"""Carry a model on in GTSAM: fgai.to_gtsam gives the factor graph, the initial Values and
the key map, and iSAM2 takes it from there.

    theta[0] -- walk -- theta[1] -- ... -- theta[n-1]
       |                  |                    |
     sin obs            sin obs              sin obs
"""

import gtsam
import numpy as np

import factorgraph_ai as fgai


def main(n: int = 30) -> dict:
    g = fgai.FactorGraph("pendulum angles seen through sin")
    theta, y = g.latent("theta", 1, count=n), g.observed("y", 1, count=n)
    g.gaussian(theta[0], mean=0.0, variance=1.0, name="prior")
    g.gaussian(theta[1:], mean=theta[:-1], variance=0.01, name="walk")
    obs = fgai.Nonlinear(np.sin, inputs=[theta], jacobian=lambda t: np.cos(t)[..., None])
    g.gaussian(y, mean=obs, variance=1e-3, name="obs")
    data = {"y": np.sin(np.linspace(0.0, 0.8, n))[:, None]}
    problem = fgai.to_gtsam(g, data)
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(0.0)
    isam = gtsam.ISAM2(params)
    isam.update(problem.graph, problem.initial)
    for _ in range(60):  # each update is one relinearised Gauss-Newton step
        isam.update()
    ours = g.compile().mode(data)["theta"]
    theirs = problem.unpack(isam.calculateEstimate())["theta"]
    print(f"iSAM2 against our mode: largest difference {np.max(np.abs(ours - theirs)):.1e}")
    return {"ours": ours, "isam2": theirs}


if __name__ == "__main__":
    main()
