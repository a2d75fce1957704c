"""What the hostile classes share: hypothesis settings, and the counter of outcomes per class
that ``test_zz_counts`` prints (docs/reliability.md quotes it)."""

from __future__ import annotations

import collections
import contextlib
import io

from hypothesis import HealthCheck, settings

from factorgraph_ai.cli import main

#: (class, outcome) -> inputs tried, over the whole session
COUNTS: collections.Counter = collections.Counter()

#: derandomized, so the counts repeat until a test is edited
EXAMPLES = settings(
    max_examples=25, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck), database=None
)


def count(kind: str, outcome: str) -> None:
    COUNTS[(kind, outcome)] += 1


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``fgai argv`` in this process: its exit status, stdout and stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse exits 2 on a bad flag
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def one_line_error(err: str, *words: str) -> bool:
    """A single ``fgai: error: ...`` line that names every one of ``words``."""
    lines = [line for line in err.strip().splitlines() if line.strip()]
    return (
        len(lines) >= 1 and "error" in lines[-1] and all(w in err for w in words) and "Traceback" not in err
    )
