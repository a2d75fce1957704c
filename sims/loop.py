"""The one closed loop: every experiment, sweep and fault run ticks through :class:`ClosedLoop`.

One tick k (t_k = k dt), in this order:

1. **sense**: the plant's readings ``y_q, y_dq = plant.sense()``; on the fast path (a plant with
   a :class:`~factorgraph_ai.sims.plant.MujocoPort` and a :class:`Tape` with noise) the state is
   copied from MuJoCo's memory into the tape's row k and the readings are that row plus the
   tick's noise, drawn up front (the same stream ``sense()`` would draw);
2. ``hooks.readings(k, y_q, y_dq) -> (y_q, y_dq)``: what the controller is given (faults
   injected, an unbatched run's row 0, extra sensors read);
3. ``hooks.disturbance(k)``: pushes, holds, obstacles acting on the plant;
4. ``hooks.before(k)``: recording of what the controller holds before its update (beliefs);
   with a :class:`Tape` the loop itself writes ``mu``, ``mu_p`` into its row k;
5. ``u = controller.step(y_q, y_dq, goal_k, goal_velocity_k)`` with the goals' row k;
6. ``hooks.after(k, u) -> u``: recording and monitoring of the tick; what it returns goes to
   the plant (a monitor may stop a row: a fault run zeroes a row that lost a joint); a
   :class:`Tape` gets ``u`` (and, after step 7, ``free_energy`` and ``spe`` when it keeps them);
7. **act**: with ``delay`` the plant steps with the previous tick's command (u_{-1} = 0, the
   2-DOF protocol's one-tick actuation delay), else with this one;
   ``plant.step(u, hooks.blocked(k))`` (the trials that meet an obstacle in this step), or on the
   fast path the command is written into MuJoCo's controls and ``port.advance()`` steps;
8. ``hooks.periodic(k)`` every 1024 ticks: the checks too costly for every tick (the plant's
   health, a progress bar).

Every hook is optional (None: not called). :meth:`ClosedLoop.run` is the hot path of every
simulation: the hooks and the plant's methods are looked up once before the ticks, and a tick
allocates nothing beyond what the controller and the hooks do.

**The compiled path.** When nothing needs Python between two ticks (the fast path's port and
tape, no per-tick hook but ``periodic``; with or without the delay) and the controller's step
is its fused tick
alone (``controller.compiled_tick()``, the u-AIC and the AIC), the ticks run inside MuJoCo's
control callback (sims/_control_callback.py): steps 1, 4, 5, 6 and 7 above, compiled, the same
numbers in the same order, with no Python and no GIL between ticks; ``hooks.periodic`` runs
between chunks of :data:`PERIOD` ticks, at the same ticks as above. ``compiled=False`` keeps
the Python ticks.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from factorgraph_ai import checks
from factorgraph_ai.values import finite_array, float_array

from . import _control_callback
from .mujoco_health import check_torque

__all__ = ["ClosedLoop", "Goals", "Hooks", "Tape", "CollisionWindows", "PERIOD"]


def whole_number(value: Any, what: str, least: int) -> int:
    """An int >= ``least`` (not a bool, 2.5 or text), or a ValueError naming ``what``."""
    return checks.count(value, what, least, error=ValueError)


def _check_tape(tape: Tape, ticks: int, q_shape: tuple[int, ...]) -> None:
    """A ValueError when the tape has too few rows or rows of another shape than the plant's state."""
    state = tuple(q_shape)
    while state and state[0] == 1:  # a batch of one writes into an unbatched row
        state = state[1:]
    try:
        fits = np.broadcast_shapes(state, tape.u.shape[1:]) == tape.u.shape[1:]
    except ValueError:
        fits = False
    if len(tape.u) < ticks or not fits:
        raise ValueError(
            f"the Tape holds {len(tape.u)} rows of shape {tape.u.shape[1:]}; this run needs {ticks} rows "
            f"of the plant's state shape {q_shape} (Tape.empty(ticks, n) is for one unbatched plant)"
        )


def _per_trial(value: ArrayLike, batch: int, what: str) -> np.ndarray:
    """A scalar or one value per trial, as [batch] floats (a ValueError naming ``what``)."""
    arr = float_array(value, what).reshape(-1)
    if arr.size not in (1, batch):
        raise ValueError(f"{what} has {arr.size} values; give one, or one per trial ({batch})")
    return np.broadcast_to(arr, (batch,)).copy()


#: ticks between two calls of ``hooks.periodic`` (a power of two: the test is one bit mask)
PERIOD = 1024


class Goals:
    """A per-tick goal and goal velocity provider: :meth:`rows` gives, for the tick times
    t [N], the goal and the goal velocity handed to ``controller.step`` at each tick.

    Built by :meth:`constant` (one set point, goal velocity given or None), :meth:`schedule`
    (a function of the times, evaluated once for the whole run) or :meth:`arrays` (rows given).
    """

    def __init__(
        self,
        rows: Callable[[np.ndarray], tuple[Sequence, Sequence]],
        whole: tuple[np.ndarray, np.ndarray | None] | None = None,
        constant: tuple[np.ndarray, np.ndarray | None] | None = None,
    ) -> None:
        self._rows = rows
        self._whole = whole  # the arrays themselves, when given as arrays (see :meth:`whole`)
        self._constant = constant  # one set point (and velocity) for every tick (see :meth:`whole`)

    @classmethod
    def constant(cls, goal: ArrayLike, goal_velocity: ArrayLike | None = None) -> Goals:
        finite_array(goal, "Goals.constant: the goal")  # checked once; handed on as given
        if goal_velocity is not None:
            finite_array(goal_velocity, "Goals.constant: the goal velocity")

        def rows(t: np.ndarray) -> tuple[Sequence, Sequence]:
            return [goal] * len(t), [goal_velocity] * len(t)

        gv = None if goal_velocity is None else np.asarray(goal_velocity, dtype=float)
        return cls(rows, constant=(np.asarray(goal, dtype=float), gv))

    @classmethod
    def arrays(cls, goal: np.ndarray, goal_velocity: np.ndarray | None) -> Goals:
        """Row k of ``goal`` [N, ...] and of ``goal_velocity`` [N, ...] (None: no velocity)."""
        finite_array(goal, "Goals: the goal rows")  # once: a NaN goal is no set point
        if goal_velocity is not None:
            finite_array(goal_velocity, "Goals: the goal velocity rows")

        def rows(t: np.ndarray) -> tuple[Sequence, Sequence]:
            if len(goal) != len(t) or (goal_velocity is not None and len(goal_velocity) != len(t)):
                raise ValueError(f"the goal rows must have one row per tick ({len(t)})")
            return list(goal), [None] * len(t) if goal_velocity is None else list(goal_velocity)

        return cls(rows, (goal, goal_velocity))

    @classmethod
    def schedule(cls, at: Callable[[np.ndarray], tuple[ArrayLike, ArrayLike | None]]) -> Goals:
        """``at(t)`` with t [N] returns (goal [N, ...], goal velocity [N, ...] or None)."""

        def rows(t: np.ndarray) -> tuple[Sequence, Sequence]:
            goal, goal_velocity = at(t)
            gv = (
                None if goal_velocity is None else float_array(goal_velocity, "Goals.schedule: goal velocity")
            )
            return cls.arrays(float_array(goal, "Goals.schedule: goal"), gv).rows(t)

        return cls(rows)

    def rows(self, t: np.ndarray) -> tuple[Sequence, Sequence]:
        return self._rows(t)

    def whole(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The goal [N, ...] and goal velocity [N, ...] (or None) as arrays, for the compiled
        path, which reads them whole (given arrays are handed over as they are; no row lists)."""
        if self._constant is not None:  # one row repeated (np.asarray of the row list costs ~0.1 us a row)
            goal, goal_velocity = self._constant
            gv = None if goal_velocity is None else np.repeat(goal_velocity[None], len(t), axis=0)
            return np.repeat(goal[None], len(t), axis=0), gv
        if self._whole is not None and len(self._whole[0]) == len(t):
            goal, goal_velocity = self._whole
            if goal_velocity is None or len(goal_velocity) == len(t):
                return np.asarray(goal, dtype=float), goal_velocity
        goal_rows, gv_rows = self.rows(t)
        gv = None if not len(gv_rows) or gv_rows[0] is None else np.asarray(gv_rows, dtype=float)
        return np.asarray(goal_rows, dtype=float), gv


@dataclass
class Hooks:
    """The loop's optional calls (see the module docstring for when each runs)."""

    readings: Callable[[int, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    disturbance: Callable[[int], object] | None = None
    before: Callable[[int], object] | None = None
    after: Callable[[int, np.ndarray], np.ndarray] | None = None
    blocked: Callable[[int], np.ndarray | None] | None = None
    periodic: Callable[[int], object] | None = None


@dataclass(frozen=True)
class Tape:
    """The loop's own recording, one row per tick, written by the loop itself (no hook call):
    the true ``state`` and the ``reading`` [2, N, n] (q's rows, then dq's: ``state[0]`` is the
    run's q [N, n], contiguous, handed out without a copy; a tick's pair ``state[:, k]`` takes
    one addition of its noise), the beliefs ``mu``, ``mu_p`` held
    before the update and the command ``u`` [N, n], and ``free_energy``, ``spe`` [N] (None: not
    read, the controllers that compute them on demand cost less).

    ``noise`` [N, 2, n], every tick's sensor noise drawn before the run, is the fast path's: with
    a plant that offers a :class:`~factorgraph_ai.sims.plant.MujocoPort` the readings are the
    state read from MuJoCo's memory plus this noise; without a port (None) the loop records what
    ``plant.sense()`` returns."""

    state: np.ndarray
    reading: np.ndarray
    mu: np.ndarray
    mu_p: np.ndarray
    u: np.ndarray
    free_energy: np.ndarray | None = None
    spe: np.ndarray | None = None
    noise: np.ndarray | None = None

    @classmethod
    def empty(cls, ticks: int, n: int, monitor: bool = True, noise: np.ndarray | None = None) -> Tape:
        """Preallocated rows for ``ticks`` ticks of ``n`` joints (free energy and SPE NaN until read)."""
        ticks, n = whole_number(ticks, "Tape.empty: ticks", 0), whole_number(n, "Tape.empty: n", 1)
        fe, spe = (np.full(ticks, np.nan), np.full(ticks, np.nan)) if monitor else (None, None)
        pair, one = np.empty((2, ticks, n)), np.empty((ticks, n))
        return cls(pair, np.empty_like(pair), one, np.empty_like(one), np.empty_like(one), fe, spe, noise)

    def rows(self) -> tuple[list, ...]:
        """Per-tick row views, built once (indexing a list is cheaper than indexing an array)."""
        return (
            list(self.state.swapaxes(0, 1)),
            list(self.reading.swapaxes(0, 1)),
            [None] * len(self.u) if self.noise is None else list(self.noise),
            list(self.reading[0]),
            list(self.reading[1]),
        )


@dataclass(frozen=True)
class CollisionWindows:
    """Per-trial blocking windows start < t < end, [B] each (zero length without collision):
    :meth:`blocked` is the ``hooks.blocked`` of a run with collisions.

    ``lo`` and ``hi`` bound all the non-empty windows, so that the ticks outside them (most
    of a run) skip the per-trial comparison; ``any_blocked`` is False when no trial is."""

    start: np.ndarray
    duration: np.ndarray
    end: np.ndarray
    any_blocked: bool
    lo: float
    hi: float
    dt: float = 1e-3

    @classmethod
    def of(cls, collision: tuple[ArrayLike, ArrayLike] | None, batch: int, dt: float) -> CollisionWindows:
        """From None or (start, duration), scalars or [B] arrays (s)."""
        if collision is None:
            tc, dur = np.zeros(batch), np.zeros(batch)
        else:
            try:
                start, duration = collision
            except (TypeError, ValueError):
                raise ValueError("collision must be None or a pair (start, duration)") from None
            tc = _per_trial(start, batch, "collision start")
            dur = _per_trial(duration, batch, "collision duration")
            if np.any(dur < 0) or not (np.all(np.isfinite(tc)) and np.all(np.isfinite(dur))):
                raise ValueError("collision start and duration must be finite, durations >= 0")
        end = tc + dur
        some = dur > 0
        any_block = bool(np.any(some))
        lo = float(np.min(tc[some])) if any_block else 0.0
        hi = float(np.max(end[some])) if any_block else 0.0
        return cls(tc, dur, end, any_block, lo, hi, float(dt))

    def at(self, t: float) -> np.ndarray | None:
        """The trials blocked at time t (bool [B]), or None when none can be."""
        if self.any_blocked and self.lo < t < self.hi:
            return (self.start < t) & (t < self.end)
        return None

    def blocked(self, k: int) -> np.ndarray | None:
        """:meth:`at` tick k (written out: it runs every tick of a run with collisions)."""
        t = k * self.dt
        if self.any_blocked and self.lo < t < self.hi:
            return (self.start < t) & (t < self.end)
        return None


class ClosedLoop:
    """``controller`` on ``plant`` for a number of ticks (see the module docstring).

    ``goals`` gives the controller's goal rows; ``delay`` the one-tick actuation delay (then
    ``u0`` is the command of tick -1, [B, n] zeros by default); ``tape`` the fast path's
    recording, used when the plant offers a :class:`~factorgraph_ai.sims.plant.MujocoPort`.
    """

    def __init__(
        self,
        controller: Any,
        plant: Any,
        goals: Goals,
        *,
        dt: float,
        hooks: Hooks | None = None,
        delay: bool = False,
        u0: np.ndarray | None = None,
        tape: Tape | None = None,
        compiled: bool = True,
    ) -> None:
        if not isinstance(goals, Goals):
            raise ValueError(f"goals must be a Goals (Goals.constant(goal), ...), got {type(goals).__name__}")
        seconds = checks.number(dt, "ClosedLoop: dt (s)", 0.0, low_open=True)
        self.controller, self.plant, self.goals, self.dt = controller, plant, goals, seconds
        self.hooks = hooks if hooks is not None else Hooks()
        self.delay, self.u0, self.tape, self.compiled = bool(delay), u0, tape, bool(compiled)
        port, fast = getattr(plant, "port", None), tape is not None and tape.noise is not None
        self.port = port() if (fast and port is not None) else None
        if fast and self.port is None:
            raise ValueError(
                "a Tape with noise (the fast path) needs a plant with a MuJoCo port (plant.port())"
            )

    def run(self, ticks: int) -> None:
        """Run ``ticks`` ticks (the hot path: everything is looked up once, before the loop)."""
        ticks = whole_number(ticks, "ClosedLoop.run: ticks", 0)
        if self.tape is not None:
            _check_tape(self.tape, ticks, np.shape(self.plant.q))
        if self.compiled and self._run_compiled(ticks):
            return
        goal_rows, gv_rows = self.goals.rows(np.arange(ticks) * self.dt)
        h, c, plant = self.hooks, self.controller, self.plant
        readings, disturb, before, after, blocked, periodic = (
            h.readings, h.disturbance, h.before, h.after, h.blocked, h.periodic
        )  # fmt: skip
        ctrl_step, sense, plant_step = c.step, plant.sense, plant.step
        port, tape, add, delay, mask = self.port, self.tape, np.add, self.delay, PERIOD - 1
        if port is not None:
            qv, dv, ctrl, advance = port.qpos, port.qvel, port.ctrl, port.advance
        read_outs = False
        if tape is not None:
            s_rows, y_rows, noise_rows, yq_rows, ydq_rows = tape.rows()
            MU, MUP, U = tape.mu, tape.mu_p, tape.u
            read_outs = tape.free_energy is not None and tape.spe is not None
            FE = tape.free_energy if tape.free_energy is not None else np.empty(0)
            SPE = tape.spe if tape.spe is not None else np.empty(0)
        u_prev = self._first_command() if delay else None
        for k in range(ticks):
            if port is not None:
                s_k = s_rows[k]
                s_k[0] = qv
                s_k[1] = dv
                add(s_k, noise_rows[k], out=y_rows[k])  # y = state + noise, q and dq at once
                y_q, y_dq = yq_rows[k], ydq_rows[k]
            else:
                y_q, y_dq = sense()
                if tape is not None:
                    s_rows[k][0], s_rows[k][1], y_rows[k][0], y_rows[k][1] = plant.q, plant.dq, y_q, y_dq
            if readings is not None:
                y_q, y_dq = readings(k, y_q, y_dq)
            if disturb is not None:
                disturb(k)
            if before is not None:
                before(k)
            if tape is not None:
                MU[k] = c.mu  # the belief held when the sensors are read, before this tick's update
                MUP[k] = c.mu_p
            u = ctrl_step(y_q, y_dq, goal_rows[k], gv_rows[k])
            if after is not None:
                u = after(k, u)
            if tape is not None:
                U[k] = u
            if delay:
                applied, u_prev = u_prev, u.copy()  # our own copy: the controller may reuse its array
            else:
                applied = u
            if port is not None:
                ctrl[:] = applied
                advance()
            else:
                plant_step(applied, None if blocked is None else blocked(k))
            if read_outs:  # the tape's read-outs of this tick's update (the plant step leaves them)
                FE[k] = c.free_energy
                SPE[k] = c.spe
            if periodic is not None and (k & mask) == mask:
                periodic(k)

    def _compiled_program(self) -> Any:
        """The controller's :class:`~factorgraph_ai.models.TickProgram` when the ticks can run
        inside MuJoCo's control callback (see the module docstring), else None."""
        h, port = self.hooks, self.port
        per_tick = (h.readings, h.disturbance, h.before, h.after, h.blocked)
        if port is None or port.data is None or any(f is not None for f in per_tick):
            return None
        program = getattr(self.controller, "compiled_tick", lambda: None)()
        return program if program is not None and _control_callback.available(port.model) else None

    def _run_compiled(self, ticks: int) -> bool:
        """The ticks inside MuJoCo's control callback; False when they cannot run there (nothing
        ran). A tick that fails its finiteness check is given to ``controller.step`` again, which
        raises the controller's own error (the tick commits nothing)."""
        program = self._compiled_program()
        if program is None or ticks <= 0:
            return False
        goal, gv = self.goals.whole(np.arange(ticks) * self.dt)
        periodic = self.hooks.periodic

        def between(done: int) -> None:
            if periodic is not None and done % PERIOD == 0:
                periodic(done - 1)

        assert self.tape is not None  # a port is only opened with the fast path's tape
        u0 = self._first_command() if self.delay else None
        failed = _control_callback.run_ticks(self.port, program, self.tape, goal, gv, between, u0)
        if failed == -1:
            return False
        if failed is not None:
            y = self.tape.reading[:, failed]
            u = self.controller.step(y[0], y[1], goal[failed], None if gv is None else gv[failed])
            # the step accepted its inputs, so its command is what failed: the same error as on the
            # Python path's torque check, never a half-recorded run
            check_torque(np.asarray(u), type(self.plant).__name__, failed * self.dt)
            raise RuntimeError(f"tick {failed}: the compiled tick failed but the controller's step did not")
        return True

    def _first_command(self) -> np.ndarray:
        if self.u0 is not None:
            shape = np.shape(self.plant.q)
            try:
                fits = np.broadcast_shapes(np.shape(self.u0), shape) == shape
            except ValueError:
                fits = False
            if not fits:
                raise ValueError(f"ClosedLoop: u0 has shape {np.shape(self.u0)}; the plant takes {shape}")
            return self.u0
        return np.zeros_like(np.asarray(self.plant.q, dtype=float))
