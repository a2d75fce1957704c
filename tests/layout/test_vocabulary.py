"""docs/metrics.md's table is the vocabulary in code, row by row."""

import re
from pathlib import Path

from factorgraph_ai.sims.metrics import METRICS

DOC = Path(__file__).resolve().parents[2] / "docs" / "metrics.md"


def _doc_rows():
    rows = {}
    for line in DOC.read_text().splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) == 4 and cells[0].startswith("`"):
            name, unit, meaning, aliases = cells
            name = name.strip("`")
            rows[name] = (unit, meaning.replace("\\|", "|"), tuple(re.findall(r"`(\w+)`", aliases)))
    return rows


def test_the_docs_table_is_the_vocabulary():
    assert _doc_rows() == {k: (m.unit, m.meaning, m.aliases) for k, m in METRICS.items()}


def test_no_alias_is_also_a_name():
    aliases = [a for m in METRICS.values() for a in m.aliases]
    assert len(aliases) == len(set(aliases)) and not set(aliases) & set(METRICS)
