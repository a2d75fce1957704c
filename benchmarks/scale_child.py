"""One side of `fgai bench scale` in its own fresh process: ``python scale_child.py SIDE N OUT``.

The child imports numpy and its side's library only (``factorgraph_ai``, whose import ends
with its warm-up, or ``gtsam``) and then starts the clock. It is a script beside the
benchmarks package, not a module of it: importing ``factorgraph_ai.benchmarks`` imports
every benchmark (the panda's MuJoCo, OpenGL, gymnasium, networkx: about a second of
imports and about 45 MB), and that import fell between the toolkit's warm-up and
its clock but before GTSAM's import, so it evicted the toolkit's code and data from the
CPU caches and not GTSAM's (issue 19: a 5-step first call measured 1.46 ms after it,
1.04 ms without it). Nothing here imports the benchmarks package; ``bench_scale``
re-exports ``problem`` and ``declare``.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

DT = 0.1


def problem(n: int, seed: int = 0):
    """(F, C, Q, R, m0, P0, ys) of the smoother: the same numbers for both sides."""
    f = np.array([[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    c = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    q = 0.1 * np.array(
        [
            [DT**3 / 3, 0, DT**2 / 2, 0],
            [0, DT**3 / 3, 0, DT**2 / 2],
            [DT**2 / 2, 0, DT, 0],
            [0, DT**2 / 2, 0, DT],
        ]
    )
    r = np.array([[0.05, 0.01], [0.01, 0.08]])
    rng = np.random.default_rng(seed)
    ys = np.cumsum(rng.normal(scale=0.1, size=(n, 2)), axis=0) + rng.normal(scale=0.2, size=(n, 2))
    return f, c, q, r, np.zeros(4), np.eye(4), ys


def declare(n: int, numbers=None):
    """The smoother as families; ``numbers`` is problem(n) made beforehand (the benchmark makes
    them before the clock on both sides), else made here."""
    import factorgraph_ai as fgai

    f, c, q, r, m0, p0, _ = problem(n) if numbers is None else numbers
    g = fgai.FactorGraph("constant-velocity smoother")
    x = g.latent("x", 4, count=n)
    y = g.observed("y", 2, count=n)
    g.gaussian(x[0], mean=m0, covariance=p0, name="prior")
    g.gaussian(x[1:], mean=f @ x[:-1], covariance=q, name="dyn")
    g.gaussian(y, mean=c @ x, covariance=r, name="obs")
    return g


def run_toolkit(n: int) -> dict:
    import factorgraph_ai  # noqa: F401 (imported before the clock, like gtsam on the other side)

    numbers = problem(n)  # before the clock, as on GTSAM's side
    ys = numbers[-1]
    start, cpu = time.perf_counter(), time.process_time()
    fe = declare(n, numbers).compile()
    mode = fe.mode({"y": ys})["x"]
    cov = fe.covariance({"y": ys})["x"]
    return {
        "seconds": time.perf_counter() - start,
        "cpu_seconds": time.process_time() - cpu,
        "backend": fe.backend,
        "mode": mode,
        "cov": cov,
    }


def run_gtsam(n: int) -> dict:
    import threading

    import gtsam

    f, c, q, r, m0, p0, ys = problem(n)
    # numpy's first inv and cholesky in a process cost 0.1 to 0.2 ms each: paid here, before the
    # clock, as the toolkit's import-time warm-up pays its own (the whitening below is this
    # benchmark's, not GTSAM's; until issue 19 this side imported the toolkit, whose warm-up
    # made these first calls for it)
    np.linalg.cholesky(np.linalg.inv(np.eye(2))).T @ np.ones(2)
    start, cpu = time.perf_counter(), time.process_time()
    wq, wr, wp = (np.linalg.cholesky(np.linalg.inv(s)).T for s in (q, r, p0))  # whitening, W'W = inverse
    unit4, unit2 = gtsam.noiseModel.Unit.Create(4), gtsam.noiseModel.Unit.Create(2)
    graph = gtsam.GaussianFactorGraph()
    graph.add(gtsam.JacobianFactor(0, wp, wp @ m0, unit4))
    for t in range(1, n):
        graph.add(gtsam.JacobianFactor(t, wq, t - 1, -wq @ f, np.zeros(4), unit4))
    for t in range(n):
        graph.add(gtsam.JacobianFactor(t, wr @ c, wr @ ys[t], unit2))
    out: dict = {}

    def solve():
        out["values"] = graph.optimize()
        out["marginals"] = gtsam.Marginals(graph, out["values"])

    old = threading.stack_size(512 * 1024 * 1024)
    thread = threading.Thread(target=solve)
    thread.start()
    thread.join()
    threading.stack_size(old)
    mode = np.stack([out["values"].at(t) for t in range(n)])
    cov = np.stack([out["marginals"].marginalCovariance(t) for t in range(n)])
    seconds, cpu_seconds = time.perf_counter() - start, time.process_time() - cpu
    return {"seconds": seconds, "cpu_seconds": cpu_seconds, "backend": "gtsam", "mode": mode, "cov": cov}


def child(side: str, n: int, out_path: str) -> None:
    """One side in this (fresh) process: time it, save its answer, print time and peak RSS."""
    import resource

    result = run_toolkit(n) if side == "toolkit" else run_gtsam(n)
    np.savez(out_path, mode=result["mode"], cov=result["cov"])
    rss_mb = _peak_rss_mb() or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    keys = ("seconds", "cpu_seconds", "backend")
    print(json.dumps({**{k: result[k] for k in keys}, "rss_mb": rss_mb}))


def _peak_rss_mb() -> float | None:
    """This process's own peak RSS (VmHWM). Linux carries ru_maxrss across exec, so a child
    spawned by a large parent (the fgai command line has imported everything) would report
    the parent's peak instead of its own."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


if __name__ == "__main__":
    child(sys.argv[1], int(sys.argv[2]), sys.argv[3])
