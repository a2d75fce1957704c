"""The sweep engine on this machine: 2-DOF trials per second on 1 and N Dask workers, the
engine's overhead against the batched chunks called directly, and Panda runs per second on
N threads and on N forked processes against one after the other (sims/batch.py).

All in one run, so the ratios compare like with like on a loaded machine. The 2-DOF sweep is
the u-AIC under +-20 % mass error with collisions; each chunk is ``--chunk`` trials of
``--seconds`` (default 1000 x 10 s = 1e4 trial-seconds, the size the overhead target is
stated for). Cluster start-up is not timed: it is paid once per job, not per chunk.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from factorgraph_ai.sims.batch import reap_forks
from factorgraph_ai.sims.sweeps import EngineOptions, open_engine, plan_chunks, sweep_spec
from factorgraph_ai.sims.sweeps.panda_runs import run_panda_chunk
from factorgraph_ai.sims.sweeps.sweep import chunk_call, collect

from ._timing import write_json

HELP = "sweep engine: 2-DOF trials/s on 1 and N Dask workers, engine overhead, threaded Panda runs"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="N (default: the cores)")
    parser.add_argument("--chunks", type=int, default=4, help="chunks in the 2-DOF sweep (default 4)")
    parser.add_argument("--chunk", type=int, default=1000, help="trials per chunk (default 1000)")
    parser.add_argument(
        "--seconds", type=float, default=10.0, help="simulated seconds per trial (default 10)"
    )
    parser.add_argument("--panda-runs", type=int, default=16, help="Panda runs per measurement (default 16)")
    parser.add_argument(
        "--panda-seconds", type=float, default=5.0, help="seconds per Panda tracking run, > 4 (default 5)"
    )
    parser.add_argument(
        "--panda-repeat",
        type=int,
        default=3,
        help="batches of each way taken in turn, the best counts (default 3)",
    )


def _spec(args: argparse.Namespace):
    return sweep_spec(
        {
            "plant": "arm2dof",
            "controllers": ["uaic"],
            "trials": args.chunks * args.chunk,
            "chunk": args.chunk,
            "duration": args.seconds,
            "model_error": {"mass": 20},
            "collision": {"probability": 0.5},
        }
    )


def _timed_sweep(spec, options: EngineOptions) -> tuple[float, dict, int]:
    """Seconds for every chunk on the engine (start-up excluded), the trials, the workers."""
    calls = [chunk_call(spec, c) for c in plan_chunks(spec)]
    names = [c.name for c in plan_chunks(spec)]
    with open_engine(options) as engine:
        workers = engine.workers
        start = time.perf_counter()
        results = {names[i]: arrays for i, arrays in engine.map(calls[0][0], [a for _, a in calls])}
        seconds = time.perf_counter() - start
    return seconds, collect(spec, results), workers


def _direct(spec) -> tuple[float, dict]:
    """The baseline: the same chunk functions called one after the other, no engine at all."""
    start = time.perf_counter()
    results = {c.name: fn(*a) for c in plan_chunks(spec) for fn, a in [chunk_call(spec, c)]}
    return time.perf_counter() - start, collect(spec, results)


def _same(a: dict, b: dict) -> bool:
    return all(np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f") for k in a)


def _cpu_seconds() -> float:
    """CPU seconds used so far by this process (all its threads) and its reaped children (the
    forked workers, counted once the pool has joined them)."""
    try:
        import resource  # microseconds (os.times counts clock ticks of 10 ms)
    except ImportError:  # not on Windows
        t = os.times()
        return t.user + t.system + t.children_user + t.children_system
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _panda_rates(runs: int, seconds: float, workers: int, repeat: int = 3) -> dict:
    """Panda tracking runs (the u-AIC, noise on) per second: one after the other, on ``workers``
    threads and on ``workers`` forked processes (sims/batch.py), each the best of ``repeat``
    batches taken in turn; and whether the three gave the same numbers.

    Beside the wall clock, each way's CPU seconds per run (its least over the repeats): on a
    machine whose cores other jobs share, the wall-clock ratio says little, but forked workers
    that spend no more CPU per run than one after the other scale with free cores:
    ``process_cpu_bound`` = workers x sequential CPU per run / the processes' CPU per run is
    the speedup of an otherwise idle machine. Threads share the GIL outside ``mj_step``, so
    for them only the wall clock on a quiet machine tells."""
    ids = np.arange(runs)
    ways = {
        "sequential": (1, "threads"),
        "threads": (workers, "threads"),
        "processes": (workers, "processes"),
    }
    best = dict.fromkeys(ways, float("inf"))
    cpu = dict.fromkeys(ways, float("inf"))
    results: dict = {}
    for _ in range(max(1, repeat)):
        for name, (n, kind) in ways.items():
            start, used = time.perf_counter(), _cpu_seconds()
            out = run_panda_chunk({"noise": {"scale": 1.0}}, "tracking", "uaic", {}, 0, ids, seconds, n, kind)
            best[name] = min(best[name], time.perf_counter() - start)
            reap_forks()  # the forks' CPU counts once they are reaped (after the batch returned)
            cpu[name] = min(cpu[name], (_cpu_seconds() - used) / runs)
            results[name] = out
    rates = {name: runs / wall for name, wall in best.items()}
    same = _same(results["sequential"], results["threads"]) and _same(
        results["sequential"], results["processes"]
    )
    bound = workers * cpu["sequential"] / cpu["processes"]
    return {"runs_per_s": rates, "cpu_s_per_run": cpu, "process_cpu_bound": bound, "identical": same}


def run(args: argparse.Namespace) -> int:
    if not args.panda_seconds > 4.0:
        raise ValueError(
            f"--panda-seconds must exceed 4 (tracking's RMSE starts at 4 s), got {args.panda_seconds}"
        )
    spec = _spec(args)
    n_trials = spec.trials
    t_direct, direct = _direct(spec)
    t1, one, _ = _timed_sweep(spec, EngineOptions(workers=1))
    tn, many, workers = _timed_sweep(spec, EngineOptions(workers=args.workers))
    print(f"2-DOF: direct {t_direct:.2f} s, 1 worker {t1:.2f} s, {workers} workers {tn:.2f} s", flush=True)
    if args.panda_repeat < 1:
        raise ValueError(f"--panda-repeat must be at least 1, got {args.panda_repeat}")
    panda = _panda_rates(args.panda_runs, args.panda_seconds, args.workers, args.panda_repeat)
    seq, thr, proc = (panda["runs_per_s"][k] for k in ("sequential", "threads", "processes"))
    payload = {
        "workers": workers,
        "trials_per_s": {"1": n_trials / t1, "N": n_trials / tn, "direct": n_trials / t_direct},
        "speedup": t1 / tn,
        "scaling_efficiency": t1 / tn / workers,
        "identical": _same(one, many) and _same(one, direct),
        "overhead_pct": 100.0 * (t1 - t_direct) / t_direct,
        "chunk_trial_seconds": args.chunk * args.seconds,
        "panda": {
            "sequential_runs_per_s": seq,
            "threaded_runs_per_s": thr,
            "process_runs_per_s": proc,
            "threads": args.workers,
            "speedup": thr / seq,
            "process_speedup": proc / seq,
            "identical": panda["identical"],
            "cpu_s_per_run": panda["cpu_s_per_run"],
            "process_cpu_bound_speedup": panda["process_cpu_bound"],
            "runs": args.panda_runs,
            "seconds_per_run": args.panda_seconds,
            "repeat": args.panda_repeat,
        },
        "load": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }
    print(f"2-DOF sweep: {n_trials} trials of {args.seconds:g} s in {args.chunks} chunks of {args.chunk}")
    print(f"  direct (no engine) {n_trials / t_direct:9.1f} trials/s")
    print(
        f"  1 worker           {n_trials / t1:9.1f} trials/s  "
        f"(engine overhead {payload['overhead_pct']:+.1f} %)"
    )
    print(f"  {workers} workers          {n_trials / tn:9.1f} trials/s  (speedup {t1 / tn:.2f}x)")
    print(f"  bit-identical 1 vs {workers} workers vs direct: {payload['identical']}")
    print(f"Panda: {args.panda_runs} tracking runs of {args.panda_seconds:g} s, u-AIC")
    print(f"  sequential         {seq:9.2f} runs/s")
    print(f"  {args.workers} threads          {thr:9.2f} runs/s  (speedup {thr / seq:.2f}x)")
    print(f"  {args.workers} processes        {proc:9.2f} runs/s  (speedup {proc / seq:.2f}x)")
    cpu = panda["cpu_s_per_run"]
    print(
        f"  CPU per run: sequential {cpu['sequential'] * 1e3:.1f} ms, threads {cpu['threads'] * 1e3:.1f} ms, "
        f"processes {cpu['processes'] * 1e3:.1f} ms (processes on {args.workers} free cores: "
        f"{panda['process_cpu_bound']:.2f}x)"
    )
    print(f"  bit-identical sequential vs threads vs processes: {panda['identical']}")
    if hasattr(os, "getloadavg"):
        print("load average (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    write_json(getattr(args, "json", None), payload)
    return 0
