"""The controllers' settings as data: one frozen dataclass per controller, written once.

The fields are the settings (their defaults the controller's), a preset is an instance
(:data:`factorgraph_ai.models.PRESETS`), and an override is :func:`dataclasses.replace`::

    from dataclasses import replace
    from factorgraph_ai.models import PRESETS, UAIC

    tuned = replace(PRESETS["UAIC"]["paper-panda"], Kp=300.0)
    UAIC(settings=tuned)                       # the same as UAIC(preset="paper-panda", Kp=300.0)

``--set KEY=VALUE`` takes its keys from the fields (:func:`setting_names`). Values are kept as
given (a scalar or one per joint); the controller checks them against ``n_joints`` when it is
built.
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass
from typing import Any

from numpy.typing import ArrayLike

from factorgraph_ai import ModelError

__all__ = ["AICSettings", "UAICSettings", "ControllerSettings", "setting_names", "settings_with"]


@dataclass(frozen=True)
class AICSettings:
    """The AIC's settings (variances as in the paper: ``sigma_*`` are variances, not std)."""

    n_joints: int | None = None
    orders: int = 3
    sigma_y0: ArrayLike = 1.0
    sigma_y1: ArrayLike = 1.0
    sigma_mu0: ArrayLike = 1.0
    sigma_mu1: ArrayLike = 1.0
    kappa_mu: ArrayLike = 200.0
    kappa_a: ArrayLike = 500.0
    tau: float = 1.0
    dt: float = 1e-3


@dataclass(frozen=True)
class UAICSettings:
    """The u-AIC's settings: the variant and its prediction reading, variances, rates, PID gains."""

    n_joints: int | None = None
    variant: str = "paper"
    #: how the paper variant reads its prediction step; None: its default, "predict-correct"
    prediction: str | None = None
    sigma_y0: ArrayLike = 1.0
    sigma_y1: ArrayLike = 1.0
    sigma_x0: ArrayLike = 1.0
    sigma_x1: ArrayLike = 1.0
    sigma_u: ArrayLike = 1.0
    kappa_mu: ArrayLike = 200.0
    kappa_u: ArrayLike = 100.0
    Kp: ArrayLike = 1.0
    Kd: ArrayLike = 0.0
    Ki: ArrayLike = 0.0
    integral_clamp: ArrayLike | None = None
    dt: float = 1e-3


ControllerSettings = AICSettings | UAICSettings


def setting_names(cls: type) -> tuple[str, ...]:
    """The field names of a settings dataclass, in declaration order."""
    return tuple(f.name for f in dataclasses.fields(cls))


def settings_with(base: Any, overrides: dict[str, Any], owner: str) -> Any:
    """``base`` with every override that is not None; an unknown key is a ModelError listing the
    valid ones, and the result must name a positive whole ``n_joints``."""
    names = setting_names(type(base))
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise ModelError(
            f"{owner} has no setting {', '.join(map(repr, unknown))}; its settings are: {', '.join(names)}"
        )
    settings = dataclasses.replace(base, **{k: v for k, v in overrides.items() if v is not None})
    joints = settings.n_joints
    if joints is None:
        raise ModelError(f"{owner} needs n_joints (or a preset)")
    if isinstance(joints, bool) or not isinstance(joints, numbers.Integral) or joints < 1:
        raise ModelError(f"{owner}: n_joints must be a positive whole number, got {joints!r}")
    return dataclasses.replace(settings, n_joints=int(joints))
