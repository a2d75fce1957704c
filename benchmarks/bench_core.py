"""One control tick of a 7-joint u-AIC-sized graph: compiled against hand-written numpy.

The graph: x = [q, q'] (14), u (7), y (14) observed, the prediction x_hat (14), and the
PID mean of u from the goal, the goal velocity and the integral state. A tick is one
descend step on x, then the action's exact mode given x. The hand-written tick is the
paper's equations as a user would type them in numpy.

Both are timed with one BLAS thread (threadpoolctl), as the core runs its small products:
OpenBLAS starts a second thread for the batch's 100 x 70 by 70 x 21 product, and on busy
cores the two threads wait for each other (issue 23). The batch is also timed with BLAS's
default threads (``batch100_blas_default`` in the JSON), side by side.

The batch's compiled tick runs as the controllers run theirs: the beliefs and inputs packed in
one preallocated array, the fused map's nonzeros summed by a compiled kernel (numpy's dense
product with ``FACTORGRAPH_AI_KERNEL=numpy``); see :func:`_packed_tick`. The ratio had crept up
to 1.04-1.10 with ``np.concatenate`` and the dense product on every tick (issue 23).
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from threadpoolctl import threadpool_limits

from factorgraph_ai import kernels

from ._timing import best_per_call_us, write_json

if TYPE_CHECKING:
    import factorgraph_ai as fgai

HELP = "time one 7-joint u-AIC tick: compiled graph vs hand-written numpy"
N = 7


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch", type=int, default=100, help="batch size of the second measurement")


def build_graph() -> tuple[fgai.FactorGraph, dict[str, np.ndarray | float]]:
    """The 7-joint graph and the numbers the hand-written tick needs (gains, precisions)."""
    import factorgraph_ai as fgai

    rng = np.random.default_rng(0)
    g = fgai.FactorGraph("7-joint u-AIC tick")
    x = g.latent("x", 2 * N)
    u = g.latent("u", N)
    y = g.observed("y", 2 * N)
    x_hat = g.given("x_hat", 2 * N)
    goal = g.given("goal", N)
    goal_v = g.given("goal_v", N)
    integral = g.given("I", N)
    kp, kd, ki = rng.uniform(10, 60, N), rng.uniform(5, 30, N), 0.01
    sigma_y = np.concatenate([np.ones(N), np.ones(N)])
    sigma_x = np.concatenate([np.full(N, 10.0), np.full(N, 20.0)])
    g.gaussian(y, mean=x, variance=sigma_y, name="p(y|x)")
    g.gaussian(x, mean=x_hat, variance=sigma_x, name="p(x)")
    g.gaussian(
        u, mean=kp * (goal - x[:N]) + kd * (goal_v - x[N:]) + ki * integral, variance=1.0, name="p(u|x)"
    )
    return g, dict(kp=kp, kd=kd, ki=ki, pi_y=1.0 / sigma_y, pi_x=1.0 / sigma_x)


def measure(
    batch: int | None, kappa: float = 51.6, dt: float = 1e-3, one_blas_thread: bool = True
) -> dict[str, float]:
    """Microseconds per tick, compiled and hand-written, unbatched (``batch=None``) or batched,
    with one BLAS thread (or, ``one_blas_thread=False``, BLAS's default)."""
    limit = threadpool_limits(1, user_api="blas") if one_blas_thread else contextlib.nullcontext()
    with limit:
        return _measure(batch, kappa, dt)


def _measure(batch: int | None, kappa: float, dt: float) -> dict[str, float]:
    g, p = build_graph()
    fe = g.compile()
    tick = fe.descent_step({"x": kappa, "u": 0.0}, dt).then(fe.conditional_mode(["u"]))
    rng = np.random.default_rng(1)
    shape = (2 * N,) if batch is None else (batch, 2 * N)
    half = shape[:-1] + (N,)
    mu = rng.normal(size=shape)
    y, x_hat = rng.normal(size=shape), rng.normal(size=shape)
    goal, goal_v, integral = rng.normal(size=half), rng.normal(size=half), rng.normal(size=half)
    pi_y, pi_x, kp, kd, ki = p["pi_y"], p["pi_x"], p["kp"], p["kd"], p["ki"]
    # last tick's action is the mode for mu, so p(u|x) adds nothing to dF/dx (as in a running controller)
    u = kp * (goal - mu[..., :N]) + kd * (goal_v - mu[..., N:]) + ki * integral
    lay = fe.layout
    tmat, t0 = tick.fused()
    sx, su = lay.z_slices["x"], lay.z_slices["u"]
    inputs = [y, x_hat, goal, goal_v, integral]
    if batch is None:  # one row: one concatenation and one matrix-vector product are the least work

        def compiled() -> tuple[np.ndarray, np.ndarray]:
            z = np.concatenate([mu, u, *inputs], axis=-1) @ tmat + t0
            return z[..., sx], z[..., su]

    else:
        product = _packed_tick(tmat, t0, [mu, u], shape[:-1])

        def compiled() -> tuple[np.ndarray, np.ndarray]:
            z = product(inputs)
            return z[..., sx], z[..., su]

    def handwritten() -> tuple[np.ndarray, np.ndarray]:
        grad = -pi_y * (y - mu) + pi_x * (mu - x_hat)
        new_mu = mu - dt * kappa * grad
        new_u = kp * (goal - new_mu[..., :N]) + kd * (goal_v - new_mu[..., N:]) + ki * integral
        return new_mu, new_u

    a, b = compiled(), handwritten()
    assert np.allclose(a[0], b[0]) and np.allclose(a[1], b[1]), "compiled and hand-written ticks disagree"
    c_us, h_us = best_per_call_us(compiled), best_per_call_us(handwritten)
    return {"compiled_us": c_us, "handwritten_us": h_us, "ratio": c_us / h_us}


def _sum_columns(v: np.ndarray, ptr: np.ndarray, idx: np.ndarray, vals: np.ndarray, out: np.ndarray) -> None:
    """out[j] = sum over column j's nonzeros k of v[idx[k]] * vals[k], for every trial at once
    (v [width, B], out [columns, B]: the trials along the last axis, so the innermost loop is
    one contiguous multiply-add over the batch). Each entry sums its terms in column order,
    as the controllers' compiled tick does (models' TICK_BATCH)."""
    for j in range(out.shape[0]):
        row = out[j]
        row[:] = 0.0
        for k in range(ptr[j], ptr[j + 1]):
            x, w = v[idx[k]], vals[k]
            for b in range(row.shape[0]):
                row[b] += x[b] * w


_KERNEL = kernels.jit()
_SUM_COLUMNS = None if _KERNEL is None else _KERNEL(_sum_columns)


def _packed_tick(
    tmat: np.ndarray, t0: np.ndarray, beliefs: list[np.ndarray], lead: tuple[int, ...]
) -> Callable[[list[np.ndarray]], np.ndarray]:
    """The compiled tick as the controllers run it (models' FusedTick): beliefs and inputs live
    in one preallocated array ``v = [z | w | 1]`` (the beliefs stay where the last product
    wrote them; a tick copies only its new inputs in), and one product ``[T; t0]' v`` writes
    the new beliefs into a preallocated result [..., columns] (a view of it): compiled, over
    the map's nonzeros (12 % of it here), or with ``FACTORGRAPH_AI_KERNEL=numpy`` numpy's
    dense product. Packing by ``np.concatenate`` on every tick and the dense product of mostly
    structural zeros were 21 of the batch's 30 us (issue 23)."""
    width, batch = tmat.shape[0], int(np.prod(lead, dtype=int))
    v = np.empty((width + 1, batch))  # the trials along the last axis (see _sum_columns)
    v[width] = 1.0
    at = 0
    for part in beliefs:
        v[at : at + part.shape[-1]] = part.reshape(batch, -1).T
        at += part.shape[-1]
    first_input = at
    tmat1 = np.vstack([tmat, t0])
    out = np.empty((tmat.shape[1], batch))
    result = out.T.reshape(*lead, tmat.shape[1])  # a view: [..., columns]
    nonzero = tmat1 != 0.0
    ptr = np.concatenate([[0], np.cumsum(nonzero.sum(axis=0))]).astype(np.int64)
    idx = np.concatenate([np.flatnonzero(nonzero[:, j]) for j in range(tmat1.shape[1])]).astype(np.int64)
    vals = np.ascontiguousarray(tmat1.T[nonzero.T])
    dense = np.ascontiguousarray(tmat1.T)

    def product(inputs: list[np.ndarray]) -> np.ndarray:
        at = first_input
        for part in inputs:
            v[at : at + part.shape[-1]] = part.reshape(batch, -1).T
            at += part.shape[-1]
        if _SUM_COLUMNS is None:
            np.matmul(dense, v, out=out)
        else:
            _SUM_COLUMNS(v, ptr, idx, vals, out)
        return result

    return product


def run(args: argparse.Namespace) -> int:
    single = measure(None)
    batched = measure(args.batch)
    default_threads = measure(args.batch, one_blas_thread=False)
    print("one 7-joint u-AIC tick (descend step on x + exact mode of u), best of 7, one BLAS thread")
    print(f"{'':>12}{'compiled':>12}{'hand-written':>15}{'ratio':>8}")
    print(
        f"{'single':>12}{single['compiled_us']:>10.2f}us{single['handwritten_us']:>13.2f}us"
        f"{single['ratio']:>8.2f}"
    )
    print(
        f"{'batch ' + str(args.batch):>12}{batched['compiled_us']:>10.2f}us"
        f"{batched['handwritten_us']:>13.2f}us{batched['ratio']:>8.2f}"
    )
    print(
        f"{'(BLAS default)':>12}{default_threads['compiled_us']:>10.2f}us"
        f"{default_threads['handwritten_us']:>13.2f}us{default_threads['ratio']:>8.2f}"
    )
    write_json(
        args.json,
        {**single, f"batch{args.batch}": batched, f"batch{args.batch}_blas_default": default_threads},
    )
    return 0
