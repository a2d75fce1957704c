"""A constant-velocity smoother of N steps (4-D state, 2-D observations, full Q and R): the
toolkit's family API (declare, compile, mode, marginals) against GTSAM used directly
(JacobianFactors, optimize, Marginals) on the same numbers.

Each side of each N runs cold, in a fresh Python process, so its peak RSS (ru_maxrss) is
its own and its first call pays what a user's first call pays; imports are done before the
clock starts on both sides. Up to SMALL steps each side is run in ``--repeats`` fresh
processes, alternating, and the best is kept (a few ms are at the mercy of the scheduler
on a busy machine); the load average is printed beside every row. GTSAM's optimize() runs
in a thread with a 512 MB stack: its recursive elimination overflows the default 8 MB at 1e5.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from ._timing import write_json

HELP = "a 4-D constant-velocity smoother, N = 5..1e5 cold: toolkit (family API) vs GTSAM, time and peak RSS"
SIZES = (5, 10, 30, 100, 300, 1_000, 10_000, 100_000)
#: sizes up to this are run in several fresh processes per side (best kept)
SMALL = 1_000
DT = 0.1


def add_arguments(parser) -> None:
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES), help="steps N to run")
    parser.add_argument(
        "--repeats", type=int, default=3, help=f"fresh processes per side up to N = {SMALL} (best kept)"
    )
    parser.add_argument(
        "--no-backends",
        action="store_true",
        help="skip the rows of dense beside sparse and auto's pick (three shapes, N = 5..100)",
    )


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


def _spawn(side: str, n: int, out_path: str) -> dict:
    code = f"from factorgraph_ai.benchmarks.bench_scale import child; child({side!r}, {n}, {out_path!r})"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _best(runs: list[dict]) -> dict:
    """The fastest run's figures (wall and CPU best separately), the largest RSS."""
    return {
        "seconds": min(r["seconds"] for r in runs),
        "cpu_seconds": min(r["cpu_seconds"] for r in runs),
        "rss_mb": max(r["rss_mb"] for r in runs),
        "backend": runs[0]["backend"],
    }


def measure(n: int, folder: str, repeats: int = 1) -> dict:
    """Both sides cold, alternating, ``repeats`` fresh processes each; the best of each side."""
    import os

    ours, theirs = f"{folder}/toolkit_{n}.npz", f"{folder}/gtsam_{n}.npz"
    runs: dict[str, list] = {"toolkit": [], "gtsam": []}
    for _ in range(max(1, repeats)):
        runs["toolkit"].append(_spawn("toolkit", n, ours))
        runs["gtsam"].append(_spawn("gtsam", n, theirs))
    a, b = _best(runs["toolkit"]), _best(runs["gtsam"])
    x, y = np.load(ours), np.load(theirs)
    diff = max(float(np.max(np.abs(x["mode"] - y["mode"]))), float(np.max(np.abs(x["cov"] - y["cov"]))))
    return {
        "N": n,
        "backend": a["backend"],
        "toolkit_s": a["seconds"],
        "gtsam_s": b["seconds"],
        "ratio": a["seconds"] / b["seconds"],
        "toolkit_cpu_s": a["cpu_seconds"],
        "gtsam_cpu_s": b["cpu_seconds"],
        "cpu_ratio": a["cpu_seconds"] / b["cpu_seconds"],
        "toolkit_rss_mb": a["rss_mb"],
        "gtsam_rss_mb": b["rss_mb"],
        "max_abs_diff": diff,
        "load_1min": os.getloadavg()[0],
    }


def _print_row(row: dict) -> None:
    ms = {k: row[k] * 1e3 for k in ("toolkit_s", "gtsam_s", "toolkit_cpu_s", "gtsam_cpu_s")}
    print(
        f"N={row['N']:>7} {row['backend']:>6}  toolkit {ms['toolkit_s']:9.2f} ms  GTSAM "
        f"{ms['gtsam_s']:9.2f} ms  ratio {row['ratio']:5.2f}  (CPU {ms['toolkit_cpu_s']:8.2f} / "
        f"{ms['gtsam_cpu_s']:8.2f} ms, ratio {row['cpu_ratio']:5.2f})  RSS "
        f"{row['toolkit_rss_mb']:6.1f} / {row['gtsam_rss_mb']:6.1f} MB  max |diff| "
        f"{row['max_abs_diff']:.1e}  load {row['load_1min']:.1f}",
        flush=True,
    )


def run(args) -> int:
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for n in args.sizes:
            rows.append(measure(n, folder, args.repeats if n <= SMALL else 1))
            _print_row(rows[-1])
    big = [r for r in rows if r["N"] >= 1000]
    if len(big) >= 2:
        ns, ts = np.log([r["N"] for r in big]), np.log([r["toolkit_s"] for r in big])
        print(f"toolkit time exponent over N >= 1e3: {np.polyfit(ns, ts, 1)[0]:.2f}")
    from .scale_declaration import declaration_figures, print_figures, solve_figures

    declaration, solve = declaration_figures(), solve_figures()
    print_figures(declaration, solve)
    payload = {"rows": rows, "per_node_declaration": declaration, "per_node_solve": solve}
    if not args.no_backends:
        from .scale_backends import backend_rows, print_rows

        backends = backend_rows()
        print_rows(backends)
        payload["backends"] = backends
    write_json(args.json, payload)
    return 0
