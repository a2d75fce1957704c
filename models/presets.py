"""Tuning presets by name, from the authors' public experiments
(shared/reference/original-settings.md, copied here as numbers with their source)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from factorgraph_ai import ModelError

from .settings import AICSettings, UAICSettings, settings_with

# Panda: sensory precisions on joints 5, 6, 7 scaled by 0.1, 0.5, 0.01 (variance = 1 / scale)
_PANDA_SENSOR_VARIANCE = 1.0 / np.array([1.0, 1.0, 1.0, 1.0, 0.1, 0.5, 0.01])

#: the u-AIC of the authors' 2-DOF MATLAB script; the collision figure changes two settings of it
_UAIC_2DOF = UAICSettings(
    n_joints=2,
    variant="matlab",
    sigma_y0=1.0,
    sigma_y1=1.0,
    sigma_x0=1.0,
    sigma_x1=1.0,
    sigma_u=1.0,
    kappa_mu=200.0,
    Kp=250.0,
    Kd=[[100.0, 0.0], [20.0, 0.0]],
    Ki=1.5,
    integral_clamp=[30.0, 3.0],
    dt=1e-3,
)

PRESETS: dict[str, dict[str, AICSettings | UAICSettings]] = {
    "AIC": {
        # Table I and the collision figure: identity precisions, kappa_mu 200, kappa_a 500
        "paper-2dof": AICSettings(
            n_joints=2,
            orders=3,
            sigma_y0=1.0,
            sigma_y1=1.0,
            sigma_mu0=1.0,
            sigma_mu1=1.0,
            kappa_mu=200.0,
            kappa_a=500.0,
            tau=1.0,
            dt=1e-3,
        ),
        # Panda: var_mu 20, var_mu' 30, var_q = var_q' = 1 (joints 5-7 scaled), kappa_mu 51.6, kappa_a 600
        "paper-panda": AICSettings(
            n_joints=7,
            orders=3,
            sigma_y0=_PANDA_SENSOR_VARIANCE,
            sigma_y1=_PANDA_SENSOR_VARIANCE,
            sigma_mu0=20.0,
            sigma_mu1=30.0,
            kappa_mu=51.6,
            kappa_a=600.0,
            tau=1.0,
            dt=1e-3,
        ),
    },
    "UAIC": {
        # Table I: the authors' 2-DOF MATLAB script (Kd as written, Ki 1.5, upper clamp [30, 3])
        "paper-2dof": _UAIC_2DOF,
        # the collision figure of the same script: effective Ki 0.05, upper clamp [1000, 100]
        "paper-2dof-figure": dataclasses.replace(_UAIC_2DOF, Ki=0.05, integral_clamp=[1000.0, 100.0]),
        # Panda: var_mu 10, var_mu' 20, Kp, Kd (joint 6 = 10), Ki 0.01, integral clamped to +-200.
        # Kp is config/config_iros_tracking.yaml of cpezzato/unbiased_aic (commit 4962fab), the
        # file launch/unbiased_aic.launch loads: k_p5 (joint 6) = 4; uAIC_tuning.yaml's 12 is not loaded
        "paper-panda": UAICSettings(
            n_joints=7,
            variant="paper",
            sigma_y0=_PANDA_SENSOR_VARIANCE,
            sigma_y1=_PANDA_SENSOR_VARIANCE,
            sigma_x0=10.0,
            sigma_x1=20.0,
            sigma_u=1.0,
            kappa_mu=51.6,
            Kp=[55.0, 35.0, 35.0, 15.0, 15.0, 4.0, 10.0],
            Kd=[30.0, 30.0, 30.0, 30.0, 30.0, 10.0, 30.0],
            Ki=0.01,
            integral_clamp=200.0,
            dt=1e-3,
        ),
    },
}


def preset_settings(controller: str, name: str) -> AICSettings | UAICSettings:
    """The settings instance of a preset, e.g. preset_settings("UAIC", "paper-2dof")."""
    if controller not in PRESETS:
        raise ModelError(f"no presets for '{controller}'; known controllers: {list(PRESETS)}")
    if name not in PRESETS[controller]:
        raise ModelError(f"{controller} has no preset '{name}'; known presets: {list(PRESETS[controller])}")
    return PRESETS[controller][name]


def load_preset(controller: str, name: str) -> dict:
    """A preset's settings as keyword arguments (lists as arrays, None left out), e.g.
    load_preset("UAIC", "paper-2dof")."""
    settings = preset_settings(controller, name)
    values = {f.name: getattr(settings, f.name) for f in dataclasses.fields(settings)}
    return {
        k: (np.array(v) if isinstance(v, (list, np.ndarray)) else v)
        for k, v in values.items()
        if v is not None
    }


def resolve_settings(
    cls: type, controller: str, preset: str | None, settings: Any, overrides: dict[str, Any]
) -> Any:
    """The settings a controller is built with: ``settings`` (an instance of ``cls``) or the
    preset's (or the class defaults), with every override that is not None applied."""
    if settings is not None and preset is not None:
        raise ModelError(f"{controller}: give preset= or settings=, not both")
    if settings is not None and not isinstance(settings, cls):
        raise ModelError(f"{controller}: settings= must be a {cls.__name__}, got {type(settings).__name__}")
    base = settings if settings is not None else (preset_settings(controller, preset) if preset else cls())
    return settings_with(base, overrides, controller)
