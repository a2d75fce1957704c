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


def test_one_verdict_vocabulary_in_the_code():
    """Verdicts are made by factorgraph_ai.sims.claims alone: no other module spells a verdict
    from a boolean, nor uses the retired words ("not measured", "not judged")."""
    from .packages import source_packages

    root = Path(__file__).resolve().parents[2]
    pattern = re.compile(r"""["']holds["'] if|["']FAILS["'] if|not measured|not judged|verdict_word""")
    offenders = [
        f"{path.relative_to(root)}: {match.group(0)}"
        for folder in source_packages().values()
        for path in sorted(folder.glob("*.py"))
        if path.name != "claims.py" or path.parent.name != "sims"
        for match in pattern.finditer(path.read_text())
    ]
    assert offenders == []
