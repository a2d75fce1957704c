"""factorgraph-ai: active inference control as factor graphs.

Declare a generative model as a FactorGraph, compile it to a FreeEnergy, then infer
beliefs and actions by gradient descent or exactly; cross-check with GTSAM; draw it.
"""

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ._compile import FreeEnergy
from ._descent import STABLE_RADIUS, AffineStep, spectral_radius
from ._errors import (
    BackendError,
    ConvergenceError,
    CovarianceTooLargeError,
    DataError,
    DimensionError,
    DivergenceError,
    DuplicateNameError,
    FolderBusyError,
    ForeignNodeError,
    GtsamError,
    IndeterminateError,
    ModelError,
    NoiseError,
    OutputFolderError,
    UnknownNodeError,
)
from ._expr import Expr, constant, stack
from ._family import Family, FamilyExpr
from ._fixed_lag import FixedLagSmoother
from ._graph import Factor, FactorGraph, Node
from ._horizon import Plan, RecedingHorizon
from ._labels import math_label
from ._maps import AffineMaps, GradientMaps
from ._mean import Nonlinear

__version__ = "0.1.0"

from ._warmup import warm_up as _warm_up  # noqa: E402 (after the names it uses)

_warm_up()


def gtsam_check(graph: FactorGraph, data: dict, **kwargs: Any) -> Any:
    """Solve the graph with GTSAM and set its MAP and marginals beside ours (see _gtsam)."""
    from ._gtsam import gtsam_check as _check

    return _check(graph, data, **kwargs)


def to_gtsam(graph: FactorGraph, data: dict, init: dict | None = None) -> Any:
    """GTSAM's factor graph, initial Values and key map of ``graph`` with ``data`` (a GtsamProblem),
    to carry a model on into iSAM2 or GTSAM's other solvers; gtsam_check solves the same."""
    from ._gtsam import to_gtsam as _to_gtsam

    return _to_gtsam(graph, data, init)


def save_drawing(fig: Any, path: str | os.PathLike) -> Path:
    """Save a drawing's matplotlib figure to a .png or .svg file through the atomic writer."""
    from ._draw import save_drawing as _save

    return _save(fig, path)


def draw_side_by_side(
    graphs: Sequence[FactorGraph], path: str | os.PathLike | None = None, titles: Sequence[str] | None = None
) -> Any:
    """Draw several graphs in one figure, left to right."""
    from ._draw import draw_side_by_side as _draw

    return _draw(graphs, path, titles=titles)


__all__ = [
    "FactorGraph",
    "Node",
    "Factor",
    "Expr",
    "Nonlinear",
    "Family",
    "FamilyExpr",
    "stack",
    "constant",
    "FreeEnergy",
    "AffineMaps",
    "GradientMaps",
    "AffineStep",
    "STABLE_RADIUS",
    "spectral_radius",
    "FixedLagSmoother",
    "RecedingHorizon",
    "Plan",
    "gtsam_check",
    "to_gtsam",
    "draw_side_by_side",
    "save_drawing",
    "math_label",
    "ModelError",
    "BackendError",
    "ConvergenceError",
    "CovarianceTooLargeError",
    "DataError",
    "DimensionError",
    "DivergenceError",
    "DuplicateNameError",
    "FolderBusyError",
    "ForeignNodeError",
    "GtsamError",
    "IndeterminateError",
    "NoiseError",
    "OutputFolderError",
    "UnknownNodeError",
]
