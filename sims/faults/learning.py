"""Precision learning on the robots with the paper presets (``learn_precision=True``):
bounded runs, the seed's learned-variance claim, and the recovery it gives from a sensor fault.

- The seed paper (Limitation 1): the AIC's belief is biased toward the goal, so the variance it
  learns around that belief is biased; the u-AIC's belief is unbiased, so it learns the sensor's
  true variance. Measured over a 20 s run tracking a minimum-jerk reference: the learned
  position variance, averaged over the last 2 s, against the encoders' true noise variance
  (1e-6 rad^2 on both robots); the claim: the u-AIC within 10 %, the AIC not.
- Recovery (after IWAI 2021): an encoder bias of 0.05 rad on joint 1 at t = 10 s; the learned
  variance of that encoder grows with the bias, so its precision fades and the belief leans on
  the prior (the u-AIC's prediction integrates the tachometer). The RMS of q - mu after the
  onset, with and without learning.

Each run is one trial (precision learning runs unbatched) on the analytic arm or a MuJoCo Panda.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from factorgraph_ai.models import make_controller

from ..claims import Claim, judge
from ..loop import ClosedLoop, Goals, Hooks
from .goals import make_schedule
from .spec import Fault, FaultInjector

#: the encoders' (and tachometers') true noise on both robots (rad, rad/s)
NOISE_STD = 1e-3
ARM_GOAL = np.array([-0.2, 0.3])
PANDA_STEP = np.array([0.3, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0])
LEARNING_FAULT = Fault("encoder", 1, "bias", at=10.0)
#: the learned variance is averaged over the run's last AVERAGE_S seconds (its last half if
#: shorter). The estimate starts from the configured variance (1 in the presets, 1e6 x the
#: noise's) and forgets it as e^(-t / 1 s): at t = 18 s the start still adds 1.5e-8, 1.5 % of
#: the true 1e-6; averaged over the last 10 s it would add ~450 % (measured: 6x the truth for
#: both controllers), which is the start value, not the controller's bias
AVERAGE_S = 2.0
NAMES = {"AIC": "aic", "u-AIC": "uaic"}


def _plant(robot: str, seed: int) -> tuple[Any, np.ndarray, np.ndarray, bool]:
    """The robot's plant (one trial), its start pose, the goal, and whether it runs the 2-DOF
    protocol's one-tick actuation delay."""
    if robot == "arm":
        from ..arm2dof.simulate import make_plant

        plant = make_plant("analytic", 1, noise_std=NOISE_STD, seed=seed)
        return plant, np.array(plant.q[0], float), ARM_GOAL, True
    from ..panda.model import load_panda
    from ..panda.sim import PandaSim
    from .panda_rig import POSE

    sim = PandaSim(load_panda(), noise_q=NOISE_STD, noise_dq=NOISE_STD, seed=seed)
    sim.reset(POSE)
    return sim, np.array(sim.q, float), POSE + PANDA_STEP, False


class _Watch:
    """The loop's hooks of a learning run: faults into the readings, then per tick the learned
    variances (summed from tick ``start`` on) and the squared belief error after ``onset``."""

    def __init__(self, controller: Any, plant: Any, fault: Fault | None, start: int, seed: int) -> None:
        self.c, self.plant, self.start, self.dt = controller, plant, start, controller.dt
        self.onset = fault.at if fault else 0.0
        self.inject = FaultInjector([[fault]] if fault else [[]], {"encoder": NOISE_STD}, seed)
        self.learned, self.err2, self.count = 0.0, 0.0, 0
        self._err = np.zeros(0)

    def readings(self, k: int, y_q: np.ndarray, y_dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y_q, y_dq = (
            np.asarray(y_q, float).reshape(-1, self.c.n),
            np.asarray(y_dq, float).reshape(-1, self.c.n),
        )
        readings = {"encoder": y_q.copy()}
        self.inject.apply(k * self.dt, readings)
        return readings["encoder"][0], y_dq[0]

    def before(self, k: int) -> None:
        self._err = np.asarray(self.plant.q, float).reshape(-1) - np.array(self.c.mu)

    def after(self, k: int, u: np.ndarray) -> np.ndarray:
        if k * self.dt >= self.onset:
            self.err2, self.count = self.err2 + float(np.mean(self._err**2)), self.count + 1
        if k >= self.start:
            self.learned = self.learned + self.c.sigma_y
        return u


def learning_run(
    robot: str, kind: str, learn: bool = True, fault: Fault | None = None, T: float = 20.0, seed: int = 0
) -> dict:
    """One trial of ``kind`` ("AIC"/"u-AIC") with the robot's paper preset, tracking the
    reference through the one closed loop; the learned variances (mean over the last AVERAGE_S
    s) and the RMS of q - mu after the fault's onset (the whole run without a fault)."""
    plant, q0, goal, delay = _plant(robot, seed)
    controller = make_controller(NAMES[kind], "arm2dof" if robot == "arm" else "panda", learn_precision=learn)
    schedule = make_schedule("reference", robot)
    controller.reset(q0)
    ticks = int(round(T / controller.dt))
    start = ticks - int(round(min(AVERAGE_S, T / 2) / controller.dt))
    watch = _Watch(controller, plant, fault, start, seed)

    def rows(t: np.ndarray) -> tuple[list, list]:
        at = [schedule.at(float(tk), q0, goal) for tk in t]
        return [g for g, _ in at], [v for _, v in at]

    hooks = Hooks(readings=watch.readings, before=watch.before, after=watch.after)
    u0 = np.zeros((1, q0.size)) if delay else None
    ClosedLoop(controller, plant, Goals(rows), dt=controller.dt, hooks=hooks, delay=delay, u0=u0).run(ticks)
    return {
        "learned_sigma_y": (np.asarray(watch.learned) / (ticks - start)).tolist(),
        "rmse_belief": float(np.sqrt(watch.err2 / max(watch.count, 1))),
        "final_error": float(np.max(np.abs(goal - np.asarray(plant.q, float).reshape(-1)))),
    }


def learned_variance(robot: str, T: float = 20.0, seed: int = 0) -> dict:
    """The learned position variance / the true one per joint, both controllers."""
    out = {}
    for kind in NAMES:
        run = learning_run(robot, kind, True, None, T, seed)
        ratio = np.asarray(run["learned_sigma_y"][0]) / NOISE_STD**2
        out[kind] = {"position_variance_ratio": ratio.tolist(), **run}
    return out


def learning_recovery(robot: str, T: float = 20.0, seed: int = 0) -> dict:
    """RMS of q - mu after the encoder bias, without and with precision learning."""
    out = {}
    for kind in NAMES:
        off = learning_run(robot, kind, False, LEARNING_FAULT, T, seed)
        on = learning_run(robot, kind, True, LEARNING_FAULT, T, seed)
        out[kind] = {
            "rmse_no_learning": off["rmse_belief"],
            "rmse_learning": on["rmse_belief"],
            "ratio": off["rmse_belief"] / max(on["rmse_belief"], 1e-300),
        }
    return out


def learning_study(robots: tuple[str, ...] = ("arm", "panda"), T: float = 20.0, seed: int = 0) -> dict:
    start = time.perf_counter()
    out: dict = {"T": T, "noise_std": NOISE_STD, "fault": LEARNING_FAULT.label}
    for robot in robots:
        out[robot] = {
            "variance": learned_variance(robot, T, seed),
            "recovery": learning_recovery(robot, T, seed),
        }
    out["claims"] = [c.as_dict() for c in learning_claims(out, robots)]
    out["seconds"] = time.perf_counter() - start
    return out


def _judged(statement: str, passed: bool, measured: str, criterion: str, cause: str) -> Claim:
    """A claim whose cause (of a FAILS) is only given when it fails."""
    return judge(statement, passed, measured, criterion, cause="" if passed else cause)


def learning_claims(study: dict, robots: tuple[str, ...]) -> list[Claim]:
    """The seed's claims per robot, as measured."""
    out = []
    for robot in robots:
        var, rec = study[robot]["variance"], study[robot]["recovery"]
        u = np.asarray(var["u-AIC"]["position_variance_ratio"])
        a = np.asarray(var["AIC"]["position_variance_ratio"])
        ratio = min(r["ratio"] for r in rec.values())
        out += [
            _judged(
                f"{robot}: the u-AIC learns its position variance within 10 % of the sensor's",
                bool(np.all(np.abs(u - 1) < 0.1)),
                f"{np.round(u, 3).tolist()} x the true variance",
                "|ratio - 1| < 0.1 on every joint",
                "the learner reads y - mu before the tick's update: an exponential filter's own "
                "error adds alpha / (2 - alpha) (alpha ~ 0.4 per tick on the 2-DOF preset: +25 %)",
            ),
            _judged(
                f"{robot}: the AIC learns a biased variance (>= 10 % above the u-AIC's)",
                bool(np.any(a / u >= 1.1)),
                f"{np.round(a, 3).tolist()} x the true variance ({np.round(a / u, 3).tolist()} x the "
                f"u-AIC's); AIC final error {var['AIC']['final_error']:.3g} rad",
                "AIC / u-AIC >= 1.1 on a joint",
                "with the sensor precision learned ~1e6 above the presets' prior precision, "
                "the AIC's pull toward the goal, Pi_mu / (Pi_y + Pi_mu), vanishes: its belief follows "
                "the sensor as the u-AIC's does, and so does its action, the gradient of that pull",
            ),
            _judged(
                f"{robot}: precision learning recovers from an encoder bias (RMS of q - mu >= 5x lower)",
                bool(ratio >= 5.0),
                ", ".join(f"{k} {r['ratio']:.3g}x" for k, r in rec.items()),
                ">= 5x for both controllers",
                "a 0.05 rad bias is learned as a variance of ~2.5e-3 (precision 400), still "
                "400x the presets' prior precision (1): the belief keeps following the biased encoder",
            ),
        ]
    return out
