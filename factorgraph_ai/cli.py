"""The ``fgai`` command line.

The toolkit defines no commands of its own: each installed package adds its subcommands
through an entry point in the group ``factorgraph_ai.cli`` (a function ``register(sub)``
taking argparse's subparsers). This package's ``pyproject.toml`` registers the models
(``demo``, ``draw``), the simulations (``table1``, ``figure``, ``reproduce``, ``panda``) and
the benchmarks (``bench``); a third-party package registers its own the same way.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import entry_points

from . import __version__
from ._errors import ModelError
from .provenance import set_command

ENTRY_POINT_GROUP = "factorgraph_ai.cli"


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line naming the flag (``fgai table1 --help`` shows the usage)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``fgai`` parser with every registered package's subcommands."""
    parser = OneLineParser(prog="fgai", description="Active inference control as factor graphs")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for entry in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        entry.load()(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``fgai``; errors in the user's input print one line and exit with status 2."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:  # loading the commands' entry points imports much: Ctrl-C may arrive there too
        args = build_parser().parse_args(argv)
        set_command(argv)
        return int(args.func(args) or 0)
    except (ModelError, ValueError, OSError) as exc:  # our errors name the input or file; no traceback
        print(f"fgai: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # true because every file goes through factorgraph_ai.files: a file is replaced only
        # once it is whole, and a folder (fgai reproduce) only once every file in it is
        print(
            "fgai: interrupted; every file is as it was or complete (the one being written was "
            "discarded, and a folder under way was not put in place)",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
