"""The fault supervisor of a batch: alarms from the free-energy residuals, isolation from the
parity residuals and the reduced-model bank, and recovery after a confirmed isolation.

Per tick and row:

1. **Alarm**: any of the acting model's normalised residual statistics above 1 (an excluded
   sensor's own residual no longer counts).
2. **Isolation candidate**, by the first rule that names one: an encoder/tachometer alarm
   r_B on joint j (``"parity r_B"``: that encoder; latched, as a bias or a drop-out shows in
   r_B only while the window spans the jump), else a camera/kinematics alarm r_A seen
   (``"parity r_A"``: the camera), else, during an alarm, the bank's unique blame
   (``"bank"``: the one reduced model that stays consistent, see loop.py).
3. **Confirmation**: the candidate is isolated once it has stayed the same for the
   confirmation time (``confirm`` s); a later candidate confirmed the same way revises it. A
   drifting encoder shows in r_A (through FK) before its slower r_B; the confirmation time
   lets r_B overrule r_A before anything is excluded.
4. **Recovery** (``exclude``): the isolated sensor is left out of the acting model, unless the
   parity checks clear it: an encoder is cleared when r_B never alarmed on it and r_A is
   quiet (camera and kinematics agree), the camera when r_A never alarmed. A bank blame that
   parity does not support is therefore reported but never acted on. One sensor out per row:
   when parity later names another one (a confirmed r_B after an r_A), the first goes back in.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from .parity import ParityAlarm

#: how long an isolation must hold before recovery acts on it (s)
CONFIRM_TIME = 0.2
#: the isolation rules, by the index ``rule`` holds (-1: none)
RULES = ("parity r_B", "parity r_A", "bank")


@dataclass
class Supervisor:
    """What the supervisor carries for B rows with n encoder joints (candidates 0..n-1) and a
    camera (candidate n); ``onset`` [B] (inf: healthy)."""

    onset: np.ndarray
    n: int
    confirm: float = CONFIRM_TIME
    B: int = field(init=False)

    def __post_init__(self) -> None:
        B = self.B = self.onset.size
        nan, none = np.full(B, np.nan), np.full(B, -1)
        self.alarm, self.alarms = np.zeros(B, bool), np.zeros(B, int)
        self.alarm_times: list[list[float]] = [[] for _ in range(B)]
        self.alarm_ticks, self.ticks = np.zeros(B, int), 0
        self.on_at_onset, self.seen_onset = np.zeros(B, bool), np.zeros(B, bool)
        self.alarm_ticks_after, self.ticks_after = np.zeros(B, int), np.zeros(B, int)
        self.detected_at = nan.copy()
        self.encoder_evidence = np.full(B, -1)  # the first joint whose r_B alarmed
        self.camera_evidence = np.zeros(B, bool)
        self.parity_alarm, self.parity_alarms = np.zeros(B, bool), np.zeros(B, int)
        self.candidate, self.candidate_rule, self.candidate_since = none.copy(), none.copy(), nan.copy()
        self.blamed, self.blamed_rule, self.isolated_at = none.copy(), none.copy(), nan.copy()
        self.excluded, self.excluded_at = none.copy(), nan.copy()
        self.revised = none.copy()  # a sensor excluded, then put back in (a wrong exclusion)
        self.unobservable = np.zeros(B, bool)

    def rows(self, rows: slice) -> Supervisor:
        """The records of ``rows`` alone: a supervisor of those rows, as if they had run alone."""
        out = copy.copy(self)
        for name, value in vars(self).items():
            if isinstance(value, np.ndarray) and value.shape[:1] == (self.B,):
                setattr(out, name, value[rows].copy())
            elif isinstance(value, list) and len(value) == self.B:
                setattr(out, name, value[rows])
        out.B = out.onset.size
        return out

    def alarms_from(self, watched: np.ndarray, t: float) -> np.ndarray:
        """Step 1, with the counts detection needs; the rows alarming now."""
        alarm: np.ndarray = np.asarray((watched > 1.0).any(axis=1))
        rising = alarm & ~self.alarm
        self.alarms += rising
        for b in np.flatnonzero(rising):
            self.alarm_times[b].append(t)
        self.alarm, after = alarm, np.asarray(t >= self.onset)
        first = after & ~self.seen_onset
        self.on_at_onset[first] = alarm[first]
        self.seen_onset |= after
        self.alarm_ticks += alarm
        self.ticks += 1
        self.alarm_ticks_after += alarm & after
        self.ticks_after += after
        # a fresh exceedance at or after the onset; one already on is judged by its time fraction
        self.detected_at[rising & after & np.isnan(self.detected_at)] = t
        return alarm

    def parity_from(self, parity: ParityAlarm) -> None:
        """Latch the parity evidence; count parity alarm events (for the healthy rows)."""
        enc = parity.encoder > 1.0
        cam = parity.camera > 1.0
        fresh = (self.encoder_evidence < 0) & enc.any(axis=1)
        self.encoder_evidence[fresh] = np.argmax(parity.encoder[fresh], axis=1)
        self.camera_evidence |= cam
        now = enc.any(axis=1) | cam
        self.parity_alarms += now & ~self.parity_alarm
        self.parity_alarm = now
        self._camera_quiet = ~cam

    def candidates_from(self, bank: np.ndarray, unique: np.ndarray, t: float) -> None:
        """Steps 2 and 3: this tick's candidate per row, and its confirmation."""
        cand, rule = np.full(self.B, -1), np.full(self.B, -1)
        banked = self.alarm & unique
        cand[banked], rule[banked] = bank[banked], 2
        cam = self.camera_evidence
        cand[cam], rule[cam] = self.n, 1
        enc = self.encoder_evidence >= 0
        cand[enc], rule[enc] = self.encoder_evidence[enc], 0
        changed = cand != self.candidate
        self.candidate_since[changed] = t
        self.candidate, self.candidate_rule = cand, rule
        held = (cand >= 0) & (t - self.candidate_since >= self.confirm - 1e-12)
        new = held & (self.blamed != cand)  # a later, stronger rule may revise the diagnosis
        self.blamed[new], self.blamed_rule[new], self.isolated_at[new] = cand[new], rule[new], t
        self._confirmed = held

    def _supported(self, cand: np.ndarray) -> np.ndarray:
        """Whether parity supports blaming ``cand`` [B]: an encoder when r_B alarmed on it or r_A
        is alarming now, the camera when r_A alarmed and no encoder's r_B did."""
        encoder = (self.encoder_evidence == cand) | ~self._camera_quiet
        camera = self.camera_evidence & (self.encoder_evidence < 0)
        return (cand >= 0) & np.where(cand < self.n, encoder, camera)

    def to_exclude(self) -> np.ndarray:
        """Step 4: the rows whose confirmed candidate parity supports and nothing is excluded yet."""
        rows = self._confirmed & (self.excluded < 0) & ~self.unobservable
        return rows & self._supported(self.candidate)

    def to_revise(self) -> np.ndarray:
        """The rows where a sensor was excluded that parity no longer supports while it supports a
        confirmed other one (the camera left out on r_A before a slower r_B named an encoder):
        the excluded sensor goes back in and the confirmed one out (still a wrong exclusion)."""
        changed = self._confirmed & (self.excluded >= 0) & (self.candidate != self.excluded)
        return changed & self._supported(self.candidate) & ~self._supported(self.excluded)
