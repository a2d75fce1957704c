"""A 200-step pendulum observed through sin(angle): the toolkit's sparse Gauss-Newton
(family API, one Nonlinear over the family) against GTSAM's Levenberg-Marquardt used
directly (a PriorFactor, and CustomFactors in Python for the dynamics and the sin()
observation), on the same numbers, from the same initial guess.

Both sides are timed in this process, best of a few repeats, after a warm-up call, so the
ratio compares the solvers, not imports.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

import numpy as np

from ._timing import write_json

T = TypeVar("T")  # what the timed call returns

HELP = "a 200-step pendulum with a sin() observation: toolkit Gauss-Newton vs GTSAM's LM"
STEPS = 200
F = np.array([[1.0, 0.05], [-0.49, 1.0]])  # a damped-free pendulum, linearised dynamics, dt = 0.05
PRIOR_MEAN, PRIOR_VAR = np.array([0.3, 0.0]), 0.1
DYN_VAR, OBS_VAR = np.array([1e-4, 1e-3]), 0.01


def add_arguments(parser) -> None:
    parser.add_argument("--steps", type=int, default=STEPS, help="pendulum steps")
    parser.add_argument("--repeat", type=int, default=5, help="repeats (best one reported)")


def observations(n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    angle = 0.3 * np.cos(0.157 * np.arange(n))
    return (np.sin(angle) + rng.normal(scale=0.1, size=n))[:, None]


def sin_of_angle(x):
    return np.sin(x[..., :1])


def sin_jacobian(x):
    return np.stack([np.cos(x[..., :1]), np.zeros_like(x[..., :1])], axis=-1)


def declare(n: int):
    import factorgraph_ai as fgai

    g = fgai.FactorGraph("pendulum")
    x, y = g.latent("x", 2, count=n), g.observed("y", 1, count=n)
    g.gaussian(x[0], mean=PRIOR_MEAN, variance=PRIOR_VAR, name="prior")
    g.gaussian(x[1:], mean=F @ x[:-1], variance=DYN_VAR, name="dyn")
    obs = fgai.Nonlinear(sin_of_angle, inputs=[x], jacobian=sin_jacobian, name="sin")
    g.gaussian(y, mean=obs, variance=OBS_VAR, name="obs")
    return g


def run_toolkit(n: int, ys: np.ndarray) -> np.ndarray:
    """Declare, compile and solve (what a user pays for one answer)."""
    fe = declare(n).compile()
    return fe.mode({"y": ys})["x"]


def gtsam_graph(n: int, ys: np.ndarray):
    import gtsam

    def dynamics(this, values, jacobians):
        a, b = this.keys()[0], this.keys()[1]
        error = values.atVector(b) - F @ values.atVector(a)
        if jacobians is not None:
            jacobians[0], jacobians[1] = -F, np.eye(2)
        return error

    def observation(y):
        def error(this, values, jacobians):
            x = values.atVector(this.keys()[0])
            if jacobians is not None:
                jacobians[0] = np.array([[-np.cos(x[0]), 0.0]])
            return np.array([y - np.sin(x[0])])

        return error

    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorVector(0, PRIOR_MEAN, gtsam.noiseModel.Isotropic.Variance(2, PRIOR_VAR)))
    dyn_noise = gtsam.noiseModel.Diagonal.Variances(DYN_VAR)
    obs_noise = gtsam.noiseModel.Isotropic.Variance(1, OBS_VAR)
    for t in range(1, n):
        graph.add(gtsam.CustomFactor(dyn_noise, gtsam.KeyVector([t - 1, t]), dynamics))
    for t in range(n):
        graph.add(gtsam.CustomFactor(obs_noise, gtsam.KeyVector([t]), observation(float(ys[t, 0]))))
    return graph


def run_gtsam(n: int, ys: np.ndarray) -> np.ndarray:
    """Build the graph and run LM from zeros, the toolkit's initial guess."""
    import gtsam

    graph = gtsam_graph(n, ys)
    initial = gtsam.Values()
    for t in range(n):
        initial.insert(t, np.zeros(2))
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-14)
    params.setMaxIterations(100)
    result = gtsam.LevenbergMarquardtOptimizer(graph, initial, params).optimize()
    return np.stack([result.atVector(t) for t in range(n)])


def best_seconds(fn: Callable[[], T], repeat: int) -> tuple[float, T]:
    out, best = fn(), float("inf")  # the first call warms caches on both sides
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def run(args) -> int:
    import gtsam  # noqa: F401 (imported before the clock, like factorgraph_ai)

    import factorgraph_ai  # noqa: F401

    ys = observations(args.steps)
    ours, mode = best_seconds(lambda: run_toolkit(args.steps, ys), args.repeat)
    theirs, reference = best_seconds(lambda: run_gtsam(args.steps, ys), args.repeat)
    diff = float(np.max(np.abs(mode - reference)))
    ratio = ours / theirs
    print(
        f"pendulum, {args.steps} steps: toolkit {ours * 1e3:.2f} ms  GTSAM LM {theirs * 1e3:.2f} ms  "
        f"ratio {ratio:.2f} (target <= 2)  max |mode diff| {diff:.1e}"
    )
    figures = {"steps": args.steps, "toolkit_s": ours, "gtsam_lm_s": theirs, "ratio": ratio}
    write_json(args.json, {**figures, "max_abs_diff": diff})
    return 0
