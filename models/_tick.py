"""A controller's tick as one product, with its read-outs folded in, in preallocated buffers.

The compiled tick is affine: v = [z, w] (this tick's beliefs and inputs) -> [z_new, extra]
(``extra``: the AIC's action change du). The read-outs are affine in v too: the whitened
residual rw = z_new @ A'L + w @ B'L + cL (F = 1/2 |rw|^2 + log_norm, and a sensor factor's
SPE is |rw|^2 over its rows). So one precomposed map M gives all three:

    o = v @ M + c,    o = [rw, extra, z_new]

and a tick is: write the inputs into v, one product, two sums of squares, the command.

Buffers: three rows ``[rw | extra | z | w | u | F, SPE]`` used in turn. The tick reads
``now`` (z from the previous product, this tick's inputs), writes its product into ``next``
(which becomes ``now`` of the following tick) and reads the integral and the previous
command from ``last``. A tick that fails its finiteness check commits nothing: ``now`` and
``last`` are untouched, so the beliefs, the last tick's inputs and read-outs stay readable.
The arrays a controller returns (u, mu, ...) are views of these buffers, valid until the
step after next: copy them to keep them longer.

Two implementations behind the same interface, chosen when the controller is built:
the numba kernel (models/_tick_kernel.py, the ``fast`` extra) when numba is installed, and
numpy otherwise; ``FACTORGRAPH_AI_KERNEL=numpy`` forces the numpy one.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

# indices into the int plan the numba kernel reads (offsets within a buffer row)
(P_N, P_NV, P_NO, P_V0, P_NRW, P_S0, P_S1, P_YQ, P_YDQ, P_GOAL, P_GV, P_I, P_Q) = range(13)
(P_U_SRC, P_U_OUT, P_FE, P_ACCUMULATE, P_CLAMP, P_LIMIT) = range(13, 19)
(P_INDPTR, P_INDICES, P_C, P_DATA) = range(19, 23)  # where M's sparse rows and c start
PLAN_SIZE = 23

KERNELS = ("numba", "numpy")


def default_kernel() -> str:
    """``numba`` when it imports (and FACTORGRAPH_AI_KERNEL is not ``numpy``), else ``numpy``."""
    wanted = os.environ.get("FACTORGRAPH_AI_KERNEL", "numba")
    if wanted == "numpy":
        return "numpy"
    try:
        from . import _tick_kernel  # noqa: F401
    except ImportError:
        return "numpy"
    return "numba"


@dataclass(frozen=True)
class TickMaps:
    """What a controller hands to :class:`FusedTick`, all on v = [z, w].

    ``step``, ``step0``: [nv, nz + ne], [nz + ne], the tick (z_new first, then ``ne`` extra
    outputs); ``readout``, ``readout0``: [nv, nrw], [nrw], the whitened residual;
    ``sensor_rows``: the rows of rw that the SPE sums; ``log_norm``: F's constant."""

    step: np.ndarray
    step0: np.ndarray
    readout: np.ndarray
    readout0: np.ndarray
    sensor_rows: slice
    log_norm: float


@dataclass(frozen=True)
class TickSlots:
    """Where the tick's inputs and its command live. Offsets are in w (inputs) or z (beliefs);
    ``None`` for an input the controller does not have.

    ``u_from``: the command's source, a slice of z (the u-AIC's mu_u) or of the extra outputs
    (the AIC's du, then ``accumulate``: u += du); ``integral``/``integral_of``: the integral's
    slot in w and the belief it integrates the error of; ``clamp_mode`` 0 none, 1 from above,
    2 both sides; ``clamp`` and ``limits`` per joint."""

    n: int
    y_q: int
    y_dq: int
    goal: int
    goal_velocity: int | None
    u_from: slice
    u_from_extra: bool
    accumulate: bool
    integral: int | None = None
    integral_of: int | None = None
    clamp_mode: int = 0
    clamp: np.ndarray | None = None
    limits: np.ndarray | None = None


class FusedTick:
    """The buffers and the one product per tick (see the module docstring)."""

    def __init__(self, nz: int, nw: int, slots: TickSlots, maps: TickMaps, kernel: str | None = None) -> None:
        self.nz, self.nw, self.n = nz, nw, slots.n
        self.slots = slots
        self.kernel = default_kernel() if kernel is None else kernel
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {self.kernel!r}")
        self.set_maps(maps)
        self.buffers = np.zeros((3, 0))
        self.allocated = False
        self.batch: int | None = None
        self.turn = 0

    # -- the map -----------------------------------------------------------------------------
    def set_maps(self, maps: TickMaps) -> None:
        """Build M = [R | T_extra | T_z] and c; a rebuilt graph (precision learning) calls it again."""
        nz = self.nz
        self.nrw = maps.readout.shape[1]
        self.ne = maps.step.shape[1] - nz
        self.M = np.ascontiguousarray(np.hstack([maps.readout, maps.step[:, nz:], maps.step[:, :nz]]))
        self.c = np.concatenate([maps.readout0, maps.step0[nz:], maps.step0[:nz]])
        self.log_norm = float(maps.log_norm)
        self.sensor_rows = maps.sensor_rows
        # entries of v no read-out depends on: the numpy tick checks them apart from F
        self.blind = np.flatnonzero(~np.any(maps.readout != 0.0, axis=1))
        self._lay_out()

    def _lay_out(self) -> None:
        """Offsets of one buffer row, and the plan and constants the kernel reads."""
        s, n = self.slots, self.n
        self.v0 = self.nrw + self.ne
        self.nv = self.nz + self.nw
        self.no = self.v0 + self.nz
        self.u_out = self.v0 + self.nv
        self.fe = self.u_out + n
        self.width = self.fe + 2
        w0 = self.v0 + self.nz
        src = self.nrw + s.u_from.start if s.u_from_extra else self.v0 + s.u_from.start
        plan = np.full(PLAN_SIZE, -1, dtype=np.int64)
        plan[[P_N, P_NV, P_NO, P_V0, P_NRW]] = n, self.nv, self.no, self.v0, self.nrw
        plan[[P_S0, P_S1]] = self.sensor_rows.start, self.sensor_rows.stop
        plan[[P_YQ, P_YDQ, P_GOAL]] = w0 + s.y_q, w0 + s.y_dq, w0 + s.goal
        if s.goal_velocity is not None:
            plan[P_GV] = w0 + s.goal_velocity
        if s.integral is not None:
            plan[P_I], plan[P_Q] = w0 + s.integral, self.v0 + s.integral_of
        plan[[P_U_SRC, P_U_OUT, P_FE]] = src, self.u_out, self.fe
        plan[[P_ACCUMULATE, P_CLAMP, P_LIMIT]] = int(s.accumulate), s.clamp_mode, int(s.limits is not None)
        clamp = np.zeros(n) if s.clamp is None else np.broadcast_to(s.clamp, (n,))
        limits = np.zeros(n) if s.limits is None else np.broadcast_to(s.limits, (n,))
        # M is mostly structural zeros (158 of 3920 entries for the Panda u-AIC): the kernel
        # keeps each row's non-zeros (CSR), which sums the same products in the same order
        rows, cols = np.nonzero(self.M)
        indptr = np.searchsorted(rows, np.arange(self.nv + 1))
        plan[P_INDPTR], plan[P_INDICES] = PLAN_SIZE, PLAN_SIZE + indptr.size
        consts = np.concatenate([[self.log_norm], clamp, limits])
        plan[P_C], plan[P_DATA] = consts.size, consts.size + self.c.size
        self.plan = np.concatenate([plan, indptr, cols]).astype(np.int64)
        self.consts = np.concatenate([consts, self.c, self.M[rows, cols]])
        self._src = slice(src, src + n)
        self._w = slice(w0, w0 + self.nw)

    # -- buffers -------------------------------------------------------------------------------
    def allocate(self, batch: int | None, z0: np.ndarray, integral0: np.ndarray | None = None) -> None:
        """Three zeroed rows (or [3, B, width]) holding z0; the integral starts at ``integral0``."""
        shape = (3, self.width) if batch is None else (3, batch, self.width)
        self.buffers = np.zeros(shape)
        self.batch = batch
        self.buffers[..., self.v0 : self.v0 + self.nz] = z0
        self.buffers[..., self.fe : self.fe + 2] = np.nan  # no read-out before the first tick
        if integral0 is not None and self.slots.integral is not None:
            self.buffers[2, ..., self.plan[P_I] : self.plan[P_I] + self.n] = integral0
        self.turn = 0
        self.allocated = True
        self._views = [self._views_of(t) for t in range(3)]
        # per-turn views of what the controller reads every tick (indexing a list is cheap)
        self.u_views = [b[..., self.u_out : self.u_out + self.n] for b in self.buffers]
        self.readout_views = [b[..., self.fe : self.fe + 2] for b in self.buffers]
        self._zeros = np.zeros(self.n if batch is None else (batch, self.n))
        if self.kernel == "numba":
            from ._tick_kernel import tick_batch, tick_single

            self._kernel = tick_single if batch is None else tick_batch

    def _views_of(self, turn: int) -> dict:
        """The named views of buffer ``turn`` as the tick uses it when it is ``now``."""
        b = self.buffers
        now, nxt, last = b[turn], b[(turn + 1) % 3], b[(turn + 2) % 3]
        p, n = self.plan, self.n

        def part(row: np.ndarray, start: int, size: int = n) -> np.ndarray:
            return row[..., start : start + size]

        views = dict(
            v=part(now, self.v0, self.nv),
            o_next=part(nxt, 0, self.no),
            rw_next=part(nxt, 0, self.nrw),
            spe_next=part(nxt, self.sensor_rows.start, self.sensor_rows.stop - self.sensor_rows.start),
            src_next=nxt[..., self._src],
            u_now=part(now, self.u_out),
            u_next=part(nxt, self.u_out),
            y_q=part(now, p[P_YQ]),
            y_dq=part(now, p[P_YDQ]),
            goal=part(now, p[P_GOAL]),
        )
        if p[P_GV] >= 0:
            views["goal_velocity"] = part(now, p[P_GV])
        if p[P_I] >= 0:
            views.update(i_now=part(now, p[P_I]), i_last=part(last, p[P_I]), q_now=part(now, p[P_Q]))
        return views

    # -- what the controller reads -------------------------------------------------------------
    def now(self) -> np.ndarray:
        """The buffer the next tick reads: the current beliefs z, the last command and read-outs."""
        return self.buffers[self.turn]

    def last(self) -> np.ndarray:
        """The buffer of the last tick: its inputs w (and its starting beliefs)."""
        return self.buffers[(self.turn + 2) % 3]

    def z(self) -> np.ndarray:
        return self.now()[..., self.v0 : self.v0 + self.nz]

    def last_z(self) -> np.ndarray:
        """The beliefs the last tick started from."""
        return self.last()[..., self.v0 : self.v0 + self.nz]

    def z_views(self, part: slice) -> list[np.ndarray]:
        """Per turn, the view of z[part] in that turn's ``now`` buffer (valid for the whole run)."""
        return [b[..., self.v0 + part.start : self.v0 + part.stop] for b in self.buffers]

    def v_views(self, part: slice, of: str = "now") -> list[np.ndarray]:
        """Per turn, the view of v[part] in that turn's ``now`` (or ``last``) buffer."""
        shift = 0 if of == "now" else 2
        return [self.buffers[(t + shift) % 3][..., self.v0 + part.start : self.v0 + part.stop] for t in range(3)]

    def u(self) -> np.ndarray:
        return self.now()[..., self.u_out : self.u_out + self.n]

    def readouts(self) -> np.ndarray:
        """[..., 2]: F and the SPE of the last tick (NaN before the first)."""
        return self.now()[..., self.fe : self.fe + 2]

    def last_inputs(self) -> np.ndarray:
        return self.last()[..., self._w]

    def now_inputs(self) -> np.ndarray:
        """w of the buffer the next tick fills (for the inputs a controller writes itself)."""
        return self.now()[..., self._w]

    def now_v(self) -> np.ndarray:
        return self._views[self.turn]["v"]

    # -- the tick --------------------------------------------------------------------------------
    def tick(self, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None) -> bool:
        """Write the inputs, one product, the read-outs and the command into the next buffer;
        True and the turn advances, or False (v held NaN or inf) and nothing is committed.
        Inputs must already fit (the numba kernel does not check shapes)."""
        gv = self._zeros if goal_velocity is None else goal_velocity
        if self.kernel == "numba":
            ok = self._numba_tick(y_q, y_dq, goal, gv)
        else:
            ok = self._numpy_tick(y_q, y_dq, goal, gv)
        if ok:
            self.turn = (self.turn + 1) % 3
        return ok

    def _numba_tick(self, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, gv: np.ndarray) -> bool:
        return self._kernel(self.buffers, self.turn, self.plan, self.consts, y_q, y_dq, goal, gv)

    def _numpy_tick(self, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, gv: np.ndarray) -> bool:
        views = self._views[self.turn]
        views["y_q"][...] = y_q
        views["y_dq"][...] = y_dq
        views["goal"][...] = goal
        if "goal_velocity" in views:
            views["goal_velocity"][...] = gv
        if "i_now" in views:
            self._integrate(views)
        v, o = views["v"], views["o_next"]
        if self.batch is None:
            np.dot(v, self.M, out=o)
        else:
            np.matmul(v, self.M, out=o)
        np.add(o, self.c, out=o)
        if not self._readouts(views):
            return False
        self._command(views)
        return True

    def _integrate(self, views: dict) -> None:
        """I = (I_last + goal) - mu, clamped, in place in this tick's input slot."""
        i_now, s = views["i_now"], self.slots
        np.add(views["i_last"], views["goal"], out=i_now)
        np.subtract(i_now, views["q_now"], out=i_now)
        if s.clamp_mode >= 1:
            np.minimum(i_now, s.clamp, out=i_now)
        if s.clamp_mode == 2:
            np.maximum(i_now, -s.clamp, out=i_now)  # type: ignore[operator]

    def _readouts(self, views: dict) -> bool:
        """F and the SPE into the next buffer; False when v is not finite (F is NaN or inf, or an
        entry no read-out sees is). A finite v whose F overflows goes on, as the kernel does."""
        rw, sp = views["rw_next"], views["spe_next"]
        if self.batch is None:
            f, spe = float(np.dot(rw, rw)), float(np.dot(sp, sp))
            finite = math.isfinite(f)
        else:
            f, spe = np.einsum("bi,bi->b", rw, rw), np.einsum("bi,bi->b", sp, sp)
            finite = math.isfinite(f.sum())
        v = views["v"]
        if self.blind.size:
            finite = finite and math.isfinite(v[..., self.blind].sum())
        if not finite and not np.isfinite(v).all():
            return False
        out = self.buffers[(self.turn + 1) % 3]
        out[..., self.fe] = 0.5 * f + self.log_norm
        out[..., self.fe + 1] = spe
        return True

    def _command(self, views: dict) -> None:
        s, u = self.slots, views["u_next"]
        if s.accumulate:
            np.add(views["u_now"], views["src_next"], out=u)
        else:
            np.copyto(u, views["src_next"])
        if s.limits is not None:
            np.clip(u, -s.limits, s.limits, out=u)
