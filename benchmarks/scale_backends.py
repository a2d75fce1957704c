"""Dense beside sparse, and auto's pick, for `fgai bench scale` (issue 19: "auto never picks
a backend more than 1.2x slower than the other").

Each row times declare + compile + mode + marginals on both backends, alternating, in this
one process (best of ``repeats``, CPU time), for three shapes of graph: the 4-D
constant-velocity chain of the scale benchmark, a wider 12-D state with 6-D observations,
and a nonlinear pendulum chain (a ``Nonlinear`` sensor, solved by Gauss-Newton).
"""

from __future__ import annotations

import gc
import time

import numpy as np

#: shape -> steps N; each list brackets auto's limit (FreeEnergy.DENSE_LIMIT = 168 latent
#: entries: N = 42 / 43 of the 4-D chain, 14 / 15 of the 12-D state; NONLINEAR_DENSE_LIMIT =
#: 80: N = 40 / 41 of the 2-D pendulum), so the rows check the pick where it is closest
SIZES = {
    "cv chain": (5, 10, 30, 40, 42, 43, 50, 100),
    "wide state": (5, 10, 12, 14, 15, 20, 50),
    "nonlinear": (5, 10, 30, 40, 41, 50, 100),
}
SHAPES = tuple(SIZES)


def _cv(n: int, width: int = 1):
    """``width`` independent 4-D constant-velocity tracks side by side, 2-D observations each."""
    import factorgraph_ai as fgai

    from .bench_scale import problem

    f, c, q, r, m0, p0, ys = problem(n)
    eye = np.eye(width)
    big = [np.kron(eye, a) for a in (f, c, q, r, p0)]
    g = fgai.FactorGraph(f"cv x{width}")
    x, y = g.latent("x", 4 * width, count=n), g.observed("y", 2 * width, count=n)
    g.gaussian(x[0], mean=np.zeros(4 * width), covariance=big[4], name="prior")
    g.gaussian(x[1:], mean=big[0] @ x[:-1], covariance=big[2], name="dyn")
    g.gaussian(y, mean=big[1] @ x, covariance=big[3], name="obs")
    return g, {"y": np.tile(ys, (1, width))}


def _pendulum(n: int):
    import factorgraph_ai as fgai

    g = fgai.FactorGraph("pendulum")
    x, y = g.latent("x", 2, count=n), g.observed("y", 1, count=n)
    g.gaussian(x[0], mean=np.array([0.3, 0.0]), variance=0.1, name="prior")
    g.gaussian(x[1:], mean=np.array([[1.0, 0.05], [-0.49, 1.0]]) @ x[:-1], variance=1e-3, name="dyn")

    def jac(v):
        return np.stack([np.cos(v[..., :1]), 0.0 * v[..., :1]], axis=-1)

    g.gaussian(y, mean=fgai.Nonlinear(lambda v: np.sin(v[..., :1]), inputs=[x], jacobian=jac), variance=0.01)
    angle = 0.3 * np.cos(0.157 * np.arange(n))
    return g, {"y": np.sin(angle)[:, None] + 0.05}


def make(shape: str, n: int):
    """(graph, data) of one shape at N steps."""
    if shape == "cv chain":
        return _cv(n)
    if shape == "wide state":
        return _cv(n, width=3)
    return _pendulum(n)


def _once(shape: str, n: int, backend: str) -> tuple[float, str]:
    """CPU seconds of declare + compile + mode + marginals, and the backend compiled."""
    gc.collect()
    start = time.process_time()
    g, data = make(shape, n)
    fe = g.compile(backend=backend)
    fe.covariance(data, beliefs=fe.mode(data)) if not fe.is_affine else (fe.mode(data), fe.covariance(data))
    return time.process_time() - start, fe.backend


def backend_row(shape: str, n: int, repeats: int = 5) -> dict:
    """Both backends and auto, alternating, best of ``repeats`` each."""
    times: dict[str, list[float]] = {"dense": [], "sparse": [], "auto": []}
    pick = ""
    for _ in range(repeats):
        for backend in times:
            seconds, compiled = _once(shape, n, backend)
            times[backend].append(seconds)
            if backend == "auto":
                pick = compiled
    best = {k: min(v) for k, v in times.items()}
    g, _ = make(shape, n)
    nz = sum(node.size * (node.count if node.is_family else 1) for node in g.latents)
    fastest = min(best["dense"], best["sparse"])
    return {
        "shape": shape,
        "N": n,
        "latent_entries": nz,
        "dense_cpu_s": best["dense"],
        "sparse_cpu_s": best["sparse"],
        "auto_pick": pick,
        "pick_over_best": best[pick] / fastest,
    }


def backend_rows(sizes=SIZES, repeats: int = 5) -> list[dict]:
    """Rows for every shape and N of ``sizes`` (shape -> steps)."""
    for shape in sizes:  # one warm-up of every path, so no row pays a first call
        for backend in ("dense", "sparse"):
            _once(shape, 3, backend)
    return [backend_row(shape, n, repeats) for shape, steps in sizes.items() for n in steps]


def print_rows(rows: list[dict]) -> None:
    import os

    load = os.getloadavg()[0]
    print(f"dense beside sparse (one process, CPU, best of repeats; load {load:.1f}):")
    for row in rows:
        print(
            f"  {row['shape']:>10} N={row['N']:>4} ({row['latent_entries']:>4} latent entries): dense "
            f"{row['dense_cpu_s'] * 1e3:7.2f} ms  sparse {row['sparse_cpu_s'] * 1e3:7.2f} ms  auto picks "
            f"{row['auto_pick']:>6} ({row['pick_over_best']:.2f}x the faster)",
            flush=True,
        )
    worst = max(rows, key=lambda r: r["pick_over_best"])
    print(f"  worst pick: {worst['pick_over_best']:.2f}x the faster ({worst['shape']}, N={worst['N']})")
