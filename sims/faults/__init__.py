"""Sensor faults on the 2-DOF arm: inject, detect from the free energy's per-factor residuals,
isolate with a bank of reduced models, recover by excluding the sensor (see docs/faults.md)."""

from .detect import FALSE_ALARM_RATE, WINDOW, MovingSum, Threshold, make_threshold
from .experiment import claims, fault_scenarios, healthy_scenarios, run_faults, run_scenario
from .loop import RECOVERIES, LoopResult, Scenario, run_batch
from .setup import arm_camera, calibrated_options, fault_controller
from .spec import KINDS, Fault, FaultError, FaultInjector, check_fault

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
]
