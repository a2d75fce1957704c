"""Sensor faults on the 2-DOF arm and the Panda: inject, detect from the free energy's
per-factor residuals (per tick or over a window), isolate by parity residuals and a bank of
reduced models, recover by excluding the sensor once the isolation holds, along a goal
schedule (a minimum-jerk reference or the Table I steps); precision learning on the robots
(see docs/faults.md)."""

from .detect import FALSE_ALARM_RATE, WINDOW, MovingSum, Threshold, make_threshold
from .experiment import claims, fault_scenarios, healthy_scenarios, run_faults, run_scenario
from .goals import GOALS, Reference, Step, make_schedule
from .learning import learning_study
from .loop import RECOVERIES, LoopResult, Scenario, run_batch
from .parity import Parity
from .rules import RULES
from .setup import arm_camera, calibrated_options, fault_controller
from .spec import KINDS, Fault, FaultError, FaultInjector, check_fault
from .supervisor import CONFIRM_TIME, Supervisor

__all__ = [
    "Fault",
    "FaultError",
    "FaultInjector",
    "KINDS",
    "check_fault",
    "Threshold",
    "make_threshold",
    "MovingSum",
    "FALSE_ALARM_RATE",
    "WINDOW",
    "Scenario",
    "LoopResult",
    "RECOVERIES",
    "run_batch",
    "run_faults",
    "run_scenario",
    "claims",
    "healthy_scenarios",
    "fault_scenarios",
    "arm_camera",
    "calibrated_options",
    "fault_controller",
    "GOALS",
    "Reference",
    "Step",
    "make_schedule",
    "RULES",
    "Parity",
    "Supervisor",
    "CONFIRM_TIME",
    "learning_study",
]
