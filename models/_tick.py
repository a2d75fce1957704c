"""A controller's tick in preallocated buffers: the compiled tick map, its read-outs from one
more product, and no allocation.

The compiled tick is affine: v = [z, w] (this tick's beliefs and inputs) -> [z_new, extra]
(``extra``: the AIC's action change du) = v @ T + t0. The read-outs are affine in v too:
the whitened residual rw = z_new @ A'L + w @ B'L + cL (F = 1/2 |rw|^2 + log_norm, and a
sensor factor's SPE is |rw|^2 over its rows) folds into rw = [v, 1] @ [R; r0], one product
for every factor's residual. In numpy the two products stay apart (stacking R beside T
would change the order in which BLAS sums T's columns). With numba (a core dependency) the
tick runs compiled (models/_tick_kernel.py): one row's whole tick, both maps as one
column-compressed product, agreeing with the numpy tick to rounding (the pinned runs hold
every result to 1e-12); a batch's tick row by row, its product bit-identical to the BLAS
matmul here. ``FACTORGRAPH_AI_KERNEL=numpy`` forces numpy.

Buffers: three rows ``[z | w | 1 | rw | scratch | u | F, SPE]``, used in turn (the
scratch holds the AIC's product [z_new, du]; the u-AIC's product lands on z itself). The tick reads
``now`` (z from the previous product, this tick's inputs), writes z_new, rw and the command
into ``next`` (which becomes ``now`` of the following tick) and reads the integral from
``last``. A tick that fails its finiteness check commits nothing: ``now`` and ``last`` are
untouched, so the beliefs, the last tick's inputs and its read-outs stay readable. The arrays
a controller returns (u, mu, ...) are views of these buffers, valid until the step after
next: copy them to keep them longer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _tick_kernel
from ._state import ViewState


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
    """Where the tick's inputs and its command live: offsets in w (inputs) or z (beliefs);
    ``goal_velocity``/``integral`` None when the controller has none.

    ``u_from``: the command's source, a slice of z (the u-AIC's mu_u) or, with
    ``accumulate``, of the extra outputs (the AIC's du: u += du); ``integral_of``: the belief
    slot whose error the integral sums; ``clamp_mode`` 0 none, 1 from above, 2 both sides;
    ``clamp`` and ``limits`` per joint."""

    n: int
    y_q: int
    y_dq: int
    goal: int
    goal_velocity: int | None
    u_from: slice
    accumulate: bool
    integral: int | None = None
    integral_of: int | None = None
    clamp_mode: int = 0
    clamp: np.ndarray | None = None
    limits: np.ndarray | None = None


@dataclass(frozen=True)
class TickProgram:
    """A controller's fused tick as data, for a loop that runs the tick compiled and without
    Python between ticks (sims' MuJoCo control callback). ``kernel(buffers, turn, y_q, y_dq,
    goal, goal_velocity, ints, floats) -> bool`` is the compiled one-row tick (the same that
    :meth:`FusedTick.tick` calls, so such a loop computes every number the controller's step
    would); the offsets are within one buffer row: the beliefs mu and mu' (the readings of
    ``controller.mu``/``mu_p``), the command ``u`` and ``fe`` (F, then the SPE). ``velocity``:
    whether the tick reads a goal velocity. The loop runs ``ticks`` ticks from ``turn`` and then
    calls :meth:`advance` so that the controller reads on from where the loop left it."""

    kernel: object
    buffers: np.ndarray
    ints: np.ndarray
    floats: np.ndarray
    turn: int
    n: int
    mu: int
    mu_p: int
    u: int
    fe: int
    velocity: bool
    owner: FusedTick
    #: (from, to, count): before each tick, the loop copies ``count`` entries of the ``last``
    #: buffer row from offset ``from`` into the ``now`` row at ``to`` (the MATLAB u-AIC's x_hat,
    #: the belief the last tick started from); count 0: nothing to copy
    carry: tuple[int, int, int] = (0, 0, 0)

    def advance(self, ticks: int) -> None:
        """Tell the controller's tick that ``ticks`` ticks ran on its buffers."""
        self.owner.turn = (self.turn + ticks) % 3
        self.owner.ticks += ticks


class FusedTick(ViewState):
    """The buffers and the tick's products (see the module docstring)."""

    def __init__(self, nz: int, nw: int, slots: TickSlots, maps: TickMaps) -> None:
        self.nz, self.nw, self.n = nz, nw, slots.n
        self.slots = slots
        self.set_maps(maps)
        self.buffers = np.zeros((3, 0))
        self.allocated = False
        self.batch: int | None = None
        self.turn = 0

    # -- the maps ------------------------------------------------------------------------------
    def _view_owners(self) -> list[np.ndarray]:
        return [self.buffers]

    def set_maps(self, maps: TickMaps) -> None:
        """Keep the tick map as compiled, and [R; r0] for the read-outs; a rebuilt graph
        (precision learning) calls this again (same layout, new numbers).

        The read-out product carries one more column, the sum of the entries of v that the
        tick uses but no residual depends on (the u-AIC's goal and integral: at the action's
        mode, p(u|x)'s residual does not depend on them): NaN or inf there reaches the check
        too, so F and that column are the tick's one finiteness check."""
        self.T, self.t0 = maps.step, maps.step0
        used = np.any(maps.step != 0.0, axis=1)
        blind = used & ~np.any(maps.readout != 0.0, axis=1)
        check = np.append(blind.astype(float), 0.0)[:, None]
        self.R1 = np.ascontiguousarray(np.hstack([np.vstack([maps.readout, maps.readout0]), check]))
        self.log_norm = float(maps.log_norm)
        self.sensor_rows = maps.sensor_rows
        self.nrw = maps.readout.shape[1]
        self.ne = maps.step.shape[1] - self.nz
        self._lay_out()

    def _lay_out(self) -> None:
        """Offsets of one buffer row: [z | w | 1 | rw | scratch | u | F, SPE]."""
        self.nv = self.nz + self.nw
        self.one = self.nv
        self.rw = self.one + 1
        self.scratch = self.rw + self.nrw + 1  # rw, then the check column
        self.u_out = self.scratch + (self.nz + self.ne if self.ne else 0)
        self.fe = self.u_out + self.n
        self.width = self.fe + 2
        self._plan = self._kernel_plan()

    def _kernel_plan(self) -> np.ndarray:
        """The offsets the compiled tick reads (see ``_tick_kernel.PLAN`` for their order)."""
        s = self.slots
        known = {
            "nz": self.nz,
            "nv": self.nv,
            "n": self.n,
            "y_q": s.y_q,
            "y_dq": s.y_dq,
            "goal": s.goal,
            "goal_velocity": -1 if s.goal_velocity is None else s.goal_velocity,
            "integral": -1 if s.integral is None else s.integral,
            "integral_of": -1 if s.integral_of is None else s.integral_of,
            "clamp_mode": s.clamp_mode,
            "accumulate": int(s.accumulate),
            "ne": self.ne,
            "scratch": self.scratch,
            "rw": self.rw,
            "nrw": self.nrw,
            "sensor_start": self.sensor_rows.start,
            "sensor_stop": self.sensor_rows.stop,
            "u_out": self.u_out,
            "fe": self.fe,
            "u_from": s.u_from.start,
            "has_limits": int(s.limits is not None),
        }
        clamp = np.zeros(self.n) if s.clamp is None else s.clamp
        limits = np.zeros(self.n) if s.limits is None else s.limits
        self._bounds = np.array([np.broadcast_to(clamp, (self.n,)), np.broadcast_to(limits, (self.n,))])
        self._columns = ptr, idx, vals, dest = self._compressed_columns()
        known["columns"], known["nnz"] = len(dest), len(idx)
        plan = np.array([known[name] for name in _tick_kernel.PLAN], dtype=np.int64)
        self._ints = np.concatenate([plan, ptr, idx, dest])  # the row kernel's packed arguments
        self._floats = np.concatenate([vals, self._bounds.ravel(), [self.log_norm]])
        return plan

    def _compressed_columns(self) -> tuple[np.ndarray, ...]:
        """[[T; t0], [R; r0]] compressed by column (pointers, rows, values) and each column's
        place in the next buffer (the tick's product, then rw), for the compiled tick."""
        both = np.hstack([np.vstack([self.T, self.t0]), self.R1])
        columns, rows = np.nonzero(both.T)  # by column, then by row
        ptr = np.r_[0, np.cumsum(np.bincount(columns, minlength=both.shape[1]))]
        start = self.scratch if self.ne else 0
        dest = np.r_[np.arange(self.T.shape[1]) + start, np.arange(self.R1.shape[1]) + self.rw]
        return (
            ptr.astype(np.int64),
            rows.astype(np.int64),
            both[rows, columns].astype(float),
            dest.astype(np.int64),
        )

    # -- buffers -------------------------------------------------------------------------------
    def allocate(self, batch: int | None, z0: np.ndarray, integral0: np.ndarray | None = None) -> None:
        """Three zeroed rows (or [3, B, width]) holding z0; the integral starts at ``integral0``."""
        shape = (3, self.width) if batch is None else (3, batch, self.width)
        self.buffers = np.zeros(shape)
        self.batch = batch
        self.buffers[..., : self.nz] = z0
        self.buffers[..., self.one] = 1.0
        self.buffers[..., self.fe : self.fe + 2] = np.nan  # no read-out before the first tick
        s = self.slots
        if integral0 is not None and s.integral is not None:
            self.buffers[2, ..., self.nz + s.integral : self.nz + s.integral + self.n] = integral0
        self.turn = 0
        self.ticks, self._read_tick = 0, 0
        self.allocated = True
        self._turns = [self._views_of(t) for t in range(3)]
        # per-turn views of what the controller reads every tick (indexing a list is cheap)
        self.u_views = [self._u_view(b) for b in self.buffers]
        self.readout_views = [b[..., self.fe : self.fe + 2] for b in self.buffers]
        self._zeros = np.zeros(self.n if batch is None else (batch, self.n))
        self._no_velocity = self._zeros

    def _u_view(self, row: np.ndarray) -> np.ndarray:
        """Where a buffer holds its command: z's mu_u itself when nothing is added or clipped."""
        s = self.slots
        if not s.accumulate and s.limits is None:
            return row[..., s.u_from]
        return row[..., self.u_out : self.u_out + self.n]

    def _views_of(self, turn: int) -> tuple:
        """The views one tick uses when buffer ``turn`` is ``now``, in the order tick() unpacks."""
        b, s, n, nz = self.buffers, self.slots, self.n, self.nz
        now, nxt, last = b[turn], b[(turn + 1) % 3], b[(turn + 2) % 3]

        def at(row: np.ndarray, start: int, size: int = n) -> np.ndarray:
            return row[..., start : start + size]

        gv = None if s.goal_velocity is None else at(now, nz + s.goal_velocity)
        integral = None
        if s.integral is not None:
            assert s.integral_of is not None  # the controllers set integral and integral_of together
            integral = (at(now, nz + s.integral), at(last, nz + s.integral), at(now, s.integral_of))
        product = at(nxt, 0, nz) if self.ne == 0 else at(nxt, self.scratch, nz + self.ne)
        du = at(nxt, self.scratch + nz + s.u_from.start, n) if s.accumulate else None
        return (
            at(now, nz + s.y_q),
            at(now, nz + s.y_dq),
            at(now, nz + s.goal),
            gv,
            integral,
            at(now, 0, self.nv),
            at(now, 0, self.nv + 1),
            product,
            at(nxt, 0, nz),
            at(nxt, self.rw, self.nrw + 1),
            at(nxt, self.rw + self.sensor_rows.start, self.sensor_rows.stop - self.sensor_rows.start),
            nxt,
            at(now, self.u_out),
            at(nxt, self.u_out),
            du if s.accumulate else at(nxt, s.u_from.start),
        )

    def program(self, mu: slice, mu_p: slice) -> TickProgram | None:
        """This unbatched, allocated tick as a :class:`TickProgram` (None when the compiled
        kernel is off: ``FACTORGRAPH_AI_KERNEL=numpy`` or no numba); ``mu``, ``mu_p``: where the
        controller's beliefs sit in z."""
        if _tick_kernel.TICK is None or self.batch is not None or not self.allocated:
            return None
        s = self.slots
        u = s.u_from.start if (not s.accumulate and s.limits is None) else self.u_out
        return TickProgram(
            kernel=_tick_kernel.TICK, buffers=self.buffers, ints=self._ints, floats=self._floats,
            turn=self.turn, n=self.n, mu=mu.start, mu_p=mu_p.start, u=u, fe=self.fe,
            velocity=s.goal_velocity is not None, owner=self,
        )  # fmt: skip

    # -- what the controller reads -------------------------------------------------------------
    def now(self) -> np.ndarray:
        """The buffer the next tick reads: the current beliefs z, the last command and read-outs."""
        return self.buffers[self.turn]

    def last(self) -> np.ndarray:
        """The buffer of the last tick: its inputs w and the beliefs it started from."""
        return self.buffers[(self.turn + 2) % 3]

    def z(self) -> np.ndarray:
        return self.now()[..., : self.nz]

    def last_z(self) -> np.ndarray:
        return self.last()[..., : self.nz]

    def last_inputs(self) -> np.ndarray:
        return self.last()[..., self.nz : self.nv]

    def now_v(self) -> np.ndarray:
        return self.now()[..., : self.nv]

    def z_views(self, part: slice) -> list[np.ndarray]:
        """Per turn, the view of z[part] in that turn's ``now`` buffer (valid for the whole run)."""
        return [b[..., part] for b in self.buffers]

    def v_views(self, part: slice, of: str = "now") -> list[np.ndarray]:
        """Per turn, the view of v[part] in that turn's ``now`` (or ``last``) buffer."""
        shift = 0 if of == "now" else 2
        return [self.buffers[(t + shift) % 3][..., part] for t in range(3)]

    # -- the tick --------------------------------------------------------------------------------
    def tick(
        self, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None
    ) -> bool:
        """Write the inputs, the tick's product and the read-outs' into the next buffer, then
        the command; True and the turn advances, or False (v held NaN or inf) and nothing is
        committed. The arithmetic of the tick itself is the compiled map's, as before: v @ T + t0.
        An unbatched tick runs compiled when numba is installed (``_tick_kernel``).
        """
        if self.batch is None and _tick_kernel.TICK is not None:  # one row, compiled
            gv = self._no_velocity if goal_velocity is None else goal_velocity
            if not _tick_kernel.TICK(self.buffers, self.turn, y_q, y_dq, goal, gv, self._ints, self._floats):
                return False
            self.turn = (self.turn + 1) % 3
            self.ticks += 1
            return True
        if self.batch is not None and _tick_kernel.TICK_BATCH is not None:
            return self._compiled_batch_tick(y_q, y_dq, goal, goal_velocity)
        (y_q_in, y_dq_in, goal_in, gv_in, integral, v, v1, product) = self._turns[self.turn][:8]
        (z_next, rw1, sensor, nxt, u_now, u_next, u_src) = self._turns[self.turn][8:]
        y_q_in[...] = y_q
        y_dq_in[...] = y_dq
        goal_in[...] = goal
        if gv_in is not None:
            gv_in[...] = 0.0 if goal_velocity is None else goal_velocity
        if integral is not None:
            i_now, i_last, q_now = integral
            self._integrate(i_now, i_last, q_now, goal_in)
        if self.batch is not None:
            return self._batch_tick(v, product, z_next, u_now, u_next, u_src)
        np.dot(v, self.T, out=product)
        np.dot(v1, self.R1, out=rw1)
        rw = rw1[: self.nrw]
        f, spe = np.dot(rw, rw), np.dot(sensor, sensor)
        # the one finiteness check: F (and the check column) are NaN or inf when an entry of v
        # is, or when the product overflowed; either way nothing is committed
        if not math.isfinite(f + rw1[self.nrw]):
            return False
        np.add(product, self.t0, out=product)
        nxt[..., self.fe] = 0.5 * f + self.log_norm
        nxt[..., self.fe + 1] = spe
        if self.ne or self.slots.accumulate or self.slots.limits is not None:
            self._command(product, z_next, u_now, u_next, u_src)
        self.turn = (self.turn + 1) % 3
        self.ticks += 1
        return True

    def _compiled_batch_tick(
        self, y_q: np.ndarray, y_dq: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None
    ) -> bool:
        """:meth:`tick` for a batch in ``_tick_kernel`` (inputs [B, n]); F and the SPE stay on
        demand (:meth:`readouts`)."""
        gv = self._no_velocity if goal_velocity is None else goal_velocity
        assert _tick_kernel.TICK_BATCH is not None  # tick() comes here only when it is compiled
        ok = _tick_kernel.TICK_BATCH(
            self.buffers, self.turn, y_q, y_dq, goal, gv, self._plan, *self._columns,
            self._bounds, self.T.shape[1],
        )  # fmt: skip
        if ok:
            self.turn = (self.turn + 1) % 3
            self.ticks += 1
        return ok

    def _batch_tick(
        self,
        v: np.ndarray,
        product: np.ndarray,
        z_next: np.ndarray,
        u_now: np.ndarray,
        u_next: np.ndarray,
        u_src: np.ndarray,
    ) -> bool:
        """A batch's tick: the product, checked by v's sum; the read-outs are left to
        :meth:`readouts` (a Table I run never reads them, and B x nrw squares a tick add up)."""
        if not math.isfinite(v.sum()) and not np.isfinite(v).all():
            return False
        np.matmul(v, self.T, out=product)
        np.add(product, self.t0, out=product)
        self._command(product, z_next, u_now, u_next, u_src)
        self.turn = (self.turn + 1) % 3
        self.ticks += 1
        return True

    def readouts(self) -> np.ndarray:
        """[..., 2]: F and the SPE of the last tick (NaN before the first). A batch computes
        them here, once per tick, from the last tick's v: rw = [v, 1] @ [R; r0]."""
        out = self.readout_views[self.turn]
        if self.batch is None or self._read_tick == self.ticks or self.ticks == 0:
            return out
        rw = (self.last()[..., : self.nv + 1] @ self.R1)[..., : self.nrw]
        sensor = rw[..., self.sensor_rows]
        out[..., 0] = 0.5 * np.einsum("bi,bi->b", rw, rw) + self.log_norm
        out[..., 1] = np.einsum("bi,bi->b", sensor, sensor)
        self._read_tick = self.ticks
        return out

    def _integrate(self, i_now: np.ndarray, i_last: np.ndarray, q_now: np.ndarray, goal: np.ndarray) -> None:
        """I = (I_last + goal) - mu, clamped, in place in this tick's input slot."""
        s, clamp = self.slots, self.slots.clamp
        np.add(i_last, goal, out=i_now)
        np.subtract(i_now, q_now, out=i_now)
        if s.clamp_mode >= 1:
            assert clamp is not None  # a clamp_mode above 0 comes with its clamp
            np.minimum(i_now, clamp, out=i_now)
            if s.clamp_mode == 2:
                np.maximum(i_now, -clamp, out=i_now)

    def _command(
        self,
        product: np.ndarray,
        z_next: np.ndarray,
        u_now: np.ndarray,
        u_next: np.ndarray,
        u_src: np.ndarray,
    ) -> None:
        """z_new into place (the AIC's product sits in the scratch), then u: u_now + du (AIC)
        or mu_u (u-AIC), clipped to the torque limits when there are any."""
        s = self.slots
        if self.ne:
            np.copyto(z_next, product[..., : self.nz])
        if s.accumulate:
            np.add(u_now, u_src, out=u_next)
        elif s.limits is None:
            return  # u is mu_u itself (see _u_view)
        else:
            np.copyto(u_next, u_src)
        if s.limits is not None:
            np.minimum(u_next, s.limits, out=u_next)
            np.maximum(u_next, -s.limits, out=u_next)
