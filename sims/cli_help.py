"""One meaning, and one help text, per flag that several commands share.

``--seed``, ``--out``, ``--plant``, ``--variant``, ``--joints`` mean the same on every command
that takes them; their help is written here once and given to each command's flag that has none
of its own (:func:`fill_help`), so ``fgai <command> --help`` documents every flag. A flag with a
meaning of its own keeps its own help. A test walks every subcommand and fails on a flag
without help (tests/layout/test_cli_surface.py).
"""

from __future__ import annotations

import argparse

__all__ = ["STANDARD_HELP", "fill_help"]

STANDARD_HELP = {
    "--seed": "the random seed of the sensor noise and the drawn trials (a whole number >= 0; "
    "default %(default)s)",
    "--out": "the results folder to write into (default %(default)s); a folder another run or you wrote is "
    "refused (see docs/reliability.md)",
    "--plant": "the 2-DOF plant: 'analytic' (the paper's equations, Euler at 1 ms) or 'mujoco' "
    "(the same arm in MuJoCo); default %(default)s",
    "--variant": "the u-AIC variant: 'paper' (x = [q, q'] with the Euler prediction) or 'matlab' "
    "(the authors' 2-DOF script); default %(default)s",
    "--joints": "the Panda joints that follow the reference: '1' (joint 1 only) or '1-3'; "
    "default %(default)s",
}


def _subparsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    out = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                out += _subparsers(child)
    return out


def fill_help(parsers: argparse._SubParsersAction | argparse.ArgumentParser) -> None:
    """Give every shared flag without help, on these parsers and their subcommands, its help."""
    roots = list(parsers.choices.values()) if isinstance(parsers, argparse._SubParsersAction) else [parsers]
    for root in roots:
        for parser in _subparsers(root):
            for action in parser._actions:
                if action.help is None:
                    names = [o for o in action.option_strings if o in STANDARD_HELP]
                    if names:
                        action.help = STANDARD_HELP[names[0]]
