"""What one command's run shares with every controller and simulation it makes inside it.

A study (``fgai panda aic-tuning``), ``fgai panda compare`` and ``fgai faults`` build many
controllers deep inside their experiment; ``--set`` / ``--config`` must reach each of them, and
``--video`` / ``--save`` need one of the runs they simulate. Rather than thread two arguments
through every study, the command opens a :func:`run_scope`:

- ``settings``: registry name -> options (already checked by the validation layer,
  :mod:`factorgraph_ai.sims.options`); the Panda's :func:`panda_controller` and the fault rigs
  put them over the controller's preset. The options a study sets itself (the values it sweeps,
  e.g. the integral study's Ki) win over them: they are what the study measures.
- ``first_run``: the first Panda trajectory simulated inside the scope (``--video`` renders it,
  ``--save`` writes it), kept only when the scope asks for it (a run's arrays are megabytes);
- ``trials``: per-trial tables a streamed batch offers (Table I's metrics and draws of every
  trial, for ``fgai table1 --save``), kept when the scope asks for them.

Outside a scope nothing changes: no settings, nothing kept (the report, the API, the tests).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any

__all__ = ["RunScope", "run_scope", "scoped_settings", "settings_under", "offer_run", "offer_trials"]


@dataclass
class RunScope:
    """The settings of a command's run and the first trajectory it simulated (when kept)."""

    settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    keep_first_run: bool = False
    first_run: dict | None = None
    keep_trials: bool = False
    trials: dict[str, dict] = field(default_factory=dict)
    #: registry name -> the keys of ``settings`` a study set itself (its values won)
    overridden: dict[str, set[str]] = field(default_factory=dict)


_SCOPE: ContextVar[RunScope | None] = ContextVar("fgai_run_scope", default=None)


@contextmanager
def run_scope(
    settings: Mapping[str, Mapping[str, Any]] | None = None,
    keep_first_run: bool = False,
    keep_trials: bool = False,
) -> Iterator[RunScope]:
    """Open a scope: controllers made inside take ``settings[name]``; with ``keep_first_run``
    the first Panda trajectory is kept on the returned scope, with ``keep_trials`` the per-trial
    tables offered."""
    scope = RunScope(dict(settings or {}), keep_first_run, keep_trials=keep_trials)
    token = _SCOPE.set(scope)
    try:
        yield scope
    finally:
        _SCOPE.reset(token)


def scoped_settings(name: str) -> dict[str, Any]:
    """The open scope's options for registry controller ``name`` ({} outside a scope)."""
    scope = _SCOPE.get()
    return dict(scope.settings.get(name, {})) if scope is not None else {}


def settings_under(name: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` over the open scope's settings for ``name``: the keys both give are noted on
    the scope (the command says that its --set lost to the study's own value, not silently)."""
    scoped = scoped_settings(name)
    both = set(scoped) & set(options)
    scope = _SCOPE.get()
    if both and scope is not None:
        scope.overridden.setdefault(name, set()).update(both)
    return {**scoped, **options}


def offer_run(trajectory: dict) -> None:
    """Called by the run loop with each trajectory: the scope keeps the first, if it asks to."""
    scope = _SCOPE.get()
    if scope is not None and scope.keep_first_run and scope.first_run is None:
        scope.first_run = trajectory


def offer_trials(name: str, columns: Mapping[str, Any]) -> None:
    """Called by a streamed batch with its per-trial columns: kept under ``name`` if asked."""
    scope = _SCOPE.get()
    if scope is not None and scope.keep_trials:
        scope.trials[name] = dict(columns)
