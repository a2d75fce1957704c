"""The counts of the hostile classes' generated inputs by outcome (run with -s to see them;
docs/reliability.md quotes them). Runs last in the package (file order)."""

from __future__ import annotations

from .common import COUNTS


def test_zz_counts():
    if not COUNTS:
        return  # run alone: nothing to print
    classes = sorted({kind for kind, _ in COUNTS})
    for kind in classes:
        outcomes = {o: n for (k, o), n in COUNTS.items() if k == kind}
        print(
            f"{kind}: {sum(outcomes.values())} inputs: "
            + ", ".join(f"{o} {n}" for o, n in sorted(outcomes.items()))
        )
    print(f"total: {sum(COUNTS.values())} inputs")
