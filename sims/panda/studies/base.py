"""What every study shares: the :class:`Study` record the registry holds, the experiments at
the studies' (and ``--quick``) lengths, and the two measurements most studies take.

A study is one of the paper's Panda sentences with no experiment of its own in the paper:
it runs the registry's controllers with the paper's tunings, measures, and never tunes to
make its claim hold. ``quick=True`` (tests, ``fgai reproduce --quick``): tracking 5 s, the
compressed interaction script of the report's quick mode, fewer values in each sweep.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...claims import Claim
from ..experiments import interaction_experiment, interaction_metrics, tracking_experiment, tracking_metrics
from ..run import Experiment, run

__all__ = [
    "Study",
    "QUICK_TRACKING",
    "QUICK_INTERACTION",
    "tracking",
    "interaction",
    "tracking_rmse",
    "overshoot",
]

#: Quick runs: tracking and interaction shortened as in ``fgai reproduce --quick``.
QUICK_TRACKING: dict[str, Any] = dict(T=5.0)
QUICK_INTERACTION: dict[str, Any] = dict(T=8.0, push=(0.5, 1.5), pull=(2.0, 3.0), hold=(3.5, 5.5))


@dataclass(frozen=True)
class Study:
    """One study of a paper claim, as ``fgai panda <name>`` and the report read it.

    - ``name``: the command (``fgai panda <name>``) and the files' stem (``panda_<name>.json``);
    - ``help``: what it runs, in one line; ``words``: the paper's sentence it measures;
    - ``run(seed, quick) -> dict``: the JSON-able result (the JSON that ``--json`` writes);
    - ``claims(result) -> list[Claim]``: the verdicts, judged from the result alone;
    - ``draw(result, path) -> Path``: its figure; ``caption``: what the figure shows and what
      to look for in it;
    - ``controllers``: the registry names it builds (what ``--set`` and ``--config`` may tune).
    """

    name: str
    help: str
    words: str
    run: Callable[[int, bool], dict]
    claims: Callable[[dict], list[Claim]]
    draw: Callable[[dict, str | os.PathLike], Path]
    caption: str
    controllers: tuple[str, ...]


def tracking(quick: bool, **changes: Any) -> Experiment:
    """Joint 1's tracking run (quick: 5 s), with ``changes`` to its fields."""
    exp = tracking_experiment((1,), **(QUICK_TRACKING if quick else {}))
    return dataclasses.replace(exp, **changes) if changes else exp


def interaction(quick: bool) -> Experiment:
    """The interaction run (quick: the compressed script)."""
    return interaction_experiment(**(QUICK_INTERACTION if quick else {}))


def tracking_rmse(controller: Any, exp: Experiment, seed: int) -> float:
    """Joint 1's tracking RMSE over t >= 4 s."""
    return float(tracking_metrics(run(controller, exp, seed=seed))["rmse_after_4s"][0])


def overshoot(controller: Any, exp: Experiment, seed: int, joint: int = 3) -> float:
    """``joint``'s overshoot after the interaction's release."""
    return float(interaction_metrics(run(controller, exp, seed=seed), exp)["overshoot_rad"][joint - 1])
