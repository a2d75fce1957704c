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
from pathlib import Path

import numpy as np

from ._timing import write_json
from .scale_child import DT, declare, problem  # noqa: F401 (re-exported: tests, docs, benchmarks)

HELP = "a 4-D constant-velocity smoother, N = 5..1e5 cold: toolkit (family API) vs GTSAM, time and peak RSS"
SIZES = (5, 10, 30, 100, 300, 1_000, 10_000, 100_000)
#: sizes up to this are run in several fresh processes per side (best kept)
SMALL = 1_000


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


def _spawn(side: str, n: int, out_path: str) -> dict:
    script = str(Path(__file__).with_name("scale_child.py"))  # run as a script: see its docstring
    done = subprocess.run(
        [sys.executable, script, side, str(n), out_path], capture_output=True, text=True, check=True
    )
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
