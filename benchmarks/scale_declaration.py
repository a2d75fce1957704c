"""Declaring the scale benchmark's smoother node by node, as families, and with GTSAM's own
per-node loop, in one process (issue 19: "per-node declaration <= 2x family declaration").

Per step, node by node: ``latent``, ``observed`` and two ``gaussian`` calls (one of them
over ``F @ x_prev``). GTSAM's peers, built the way its users write them: a
GaussianFactorGraph taking two JacobianFactors per step (the same linear model, whitened
once before the loop), and a NonlinearFactorGraph taking a PriorFactorVector and a
BetweenFactorVector per step plus an initial value (its usual nonlinear API; a Between
factor cannot carry F, so that graph is a random walk of the same size, a peer in calls,
not in numbers). Every figure is CPU time per step, best of ``repeats``, with the previous
graph dropped first.
"""

from __future__ import annotations

import gc
import time

import numpy as np

from .bench_scale import declare, problem

SIZES = (100, 1_000, 10_000)


def per_node(steps: int, numbers):
    """The smoother declared one node and one factor at a time."""
    import factorgraph_ai as fgai

    f, c, q, r, m0, p0, _ = numbers
    g = fgai.FactorGraph("per-node smoother")
    prev = None
    for t in range(steps):
        x, y = g.latent(f"x{t}", 4), g.observed(f"y{t}", 2)
        if prev is None:
            g.gaussian(x, mean=m0, covariance=p0, name="prior")
        else:
            g.gaussian(x, mean=f @ prev, covariance=q, name=f"dyn{t}")
        g.gaussian(y, mean=c @ x, covariance=r, name=f"obs{t}")
        prev = x
    return g


def gtsam_linear(steps: int, numbers):
    """GTSAM's GaussianFactorGraph of the same model, two JacobianFactors per step (its Python
    JacobianFactor takes diagonal noise models only, so Q and R are whitened once before
    the loop, as run_gtsam does)."""
    import gtsam

    f, c, q, r, m0, p0, ys = numbers
    wq, wr, wp = (np.linalg.cholesky(np.linalg.inv(s)).T for s in (q, r, p0))  # W'W = inverse
    unit4, unit2 = gtsam.noiseModel.Unit.Create(4), gtsam.noiseModel.Unit.Create(2)
    graph = gtsam.GaussianFactorGraph()
    graph.add(gtsam.JacobianFactor(0, wp, wp @ m0, unit4))
    wq_f, wr_c, zero = -wq @ f, wr @ c, np.zeros(4)
    for t in range(steps):
        if t:
            graph.add(gtsam.JacobianFactor(t, wq, t - 1, wq_f, zero, unit4))
        graph.add(gtsam.JacobianFactor(t, wr_c, wr @ ys[t], unit2))
    return graph


def gtsam_nonlinear(steps: int, numbers):
    """GTSAM's NonlinearFactorGraph: a prior and a between factor per step, and its value."""
    import gtsam

    _, _, q, _, m0, p0, _ = numbers
    model_q, model_p = gtsam.noiseModel.Gaussian.Covariance(q), gtsam.noiseModel.Gaussian.Covariance(p0)
    graph, values, zero = gtsam.NonlinearFactorGraph(), gtsam.Values(), np.zeros(4)
    for t in range(steps):
        graph.add(gtsam.PriorFactorVector(t, m0, model_p))
        if t:
            graph.add(gtsam.BetweenFactorVector(t - 1, t, zero, model_q))
        values.insert(t, zero)
    return graph, values


def _best_per_step(build, steps: int, numbers, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        gc.collect()
        start = time.process_time()
        build(steps, numbers)
        best = min(best, time.process_time() - start)
    return best / steps


def _family(steps: int, numbers):
    return declare(steps, numbers)


def declaration_figures(sizes=SIZES, repeats: int = 3) -> dict:
    """CPU seconds per step of each way of declaring, and the ratios the issue names."""
    out: dict = {}
    for steps in sizes:
        numbers = problem(steps)
        row = {
            name: _best_per_step(build, steps, numbers, repeats)
            for name, build in (
                ("per_node", per_node),
                ("family", _family),
                ("gtsam_linear", gtsam_linear),
                ("gtsam_nonlinear", gtsam_nonlinear),
            )
        }
        row["per_node_over_family"] = row["per_node"] / row["family"]
        row["per_node_over_gtsam_linear"] = row["per_node"] / row["gtsam_linear"]
        row["per_node_over_gtsam_nonlinear"] = row["per_node"] / row["gtsam_nonlinear"]
        out[str(steps)] = row
    return out


def _solve(graph, data: dict) -> None:
    fe = graph.compile()
    fe.mode(data)
    fe.covariance(data)


def solve_figures(sizes=SIZES, repeats: int = 1) -> dict:
    """CPU seconds of declare + compile + mode + marginals, node by node and as families."""
    out: dict = {}
    for steps in sizes:
        numbers = problem(steps)
        ys = numbers[-1]
        per_node_data = {f"y{t}": ys[t] for t in range(steps)}
        best = {"per_node": float("inf"), "family": float("inf")}
        for _ in range(repeats):
            for name in best:
                gc.collect()
                start = time.process_time()
                if name == "per_node":
                    _solve(per_node(steps, numbers), per_node_data)
                else:
                    _solve(declare(steps, numbers), {"y": ys})
                best[name] = min(best[name], time.process_time() - start)
        out[str(steps)] = {
            "per_node_s": best["per_node"],
            "family_s": best["family"],
            "ratio": best["per_node"] / best["family"],
        }
    return out


def print_figures(declaration: dict, solve: dict) -> None:
    import os

    print(f"declaration, CPU us per step (best of 3, one process, load {os.getloadavg()[0]:.1f}):")
    for steps, row in declaration.items():
        us = {k: v * 1e6 for k, v in row.items() if not k.startswith("per_node_over")}
        print(
            f"  N={steps:>6}: per-node {us['per_node']:6.2f}  family {us['family']:6.3f}  GTSAM "
            f"JacobianFactor loop {us['gtsam_linear']:6.2f}  GTSAM Prior+Between loop "
            f"{us['gtsam_nonlinear']:6.2f}  per-node / family {row['per_node_over_family']:6.1f}x  "
            f"per-node / GTSAM {row['per_node_over_gtsam_linear']:4.1f}x (Jacobian), "
            f"{row['per_node_over_gtsam_nonlinear']:4.1f}x (Prior+Between)",
            flush=True,
        )
    print("declare + compile + mode + marginals, CPU (node by node vs families):")
    for steps, row in solve.items():
        print(
            f"  N={steps:>6}: per-node {row['per_node_s'] * 1e3:9.2f} ms  family "
            f"{row['family_s'] * 1e3:8.2f} ms  ratio {row['ratio']:6.1f}x",
            flush=True,
        )
