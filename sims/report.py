"""The report's parts and their one renderer: a :class:`Section` is an ordered list of
paragraphs, :class:`~factorgraph_ai.sims.table.Table` s (with their :class:`Notes`),
:class:`Figure` s (a file and a caption that says what to look for) and
:class:`~factorgraph_ai.sims.claims.Claim` s. The experiments build sections from what they
ran and measured; :func:`render` turns them into one markdown document with a contents list.
Nothing here runs an experiment or judges a claim.

>>> from factorgraph_ai.sims.claims import judge
>>> s = Section("Results").add("One paragraph.", judge("x > 1", True, "x = 2", "> 1"))
>>> print(render("A report", [s]))
# A report
<BLANKLINE>
## Contents
<BLANKLINE>
- [Results](#results)
<BLANKLINE>
## Results
<BLANKLINE>
One paragraph.
<BLANKLINE>
- **holds**: x > 1: x = 2 (criterion > 1).
<BLANKLINE>
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .claims import Claim
from .table import Table

__all__ = ["Figure", "Notes", "Section", "render", "anchor"]


@dataclass(frozen=True)
class Figure:
    """A figure file (relative to the report) and its caption: what it shows and what to look for."""

    file: str
    caption: str
    alt: str = ""


@dataclass(frozen=True)
class Notes:
    """A table with its notes written right under it, e.g. why a cell differs from the paper's;
    each note is ``(mark, text)`` and the mark also appears in the table's cell."""

    table: Table
    notes: Sequence[tuple[str, str]] = ()


Item = str | Table | Notes | Figure | Claim | Sequence[Claim]


@dataclass
class Section:
    """A heading (``level`` 2 for a part of the report, 3 and 4 below it) and its items in order."""

    title: str
    level: int = 2
    items: list[Item] = field(default_factory=list)

    def add(self, *items: Item) -> Section:
        self.items.extend(items)
        return self


def anchor(title: str) -> str:
    """The link target GitHub and mkdocs give a heading: lower case, punctuation dropped,
    spaces as hyphens."""
    text = re.sub(r"[^\w\- ]", "", title.lower())
    return text.replace(" ", "-")


def _table_lines(table: Table) -> list[str]:
    return table.markdown().splitlines()


def _item_lines(item: Item) -> list[str]:
    """One item's markdown lines, then a blank line."""
    if isinstance(item, str):
        return [item, ""]
    if isinstance(item, Claim):
        return [item.markdown(), ""]
    if isinstance(item, Table):
        return [*_table_lines(item), ""]
    if isinstance(item, Notes):
        notes = [f"- {mark} {text}" for mark, text in item.notes]
        return [*_table_lines(item.table), "", *notes, *([""] if notes else [])]
    if isinstance(item, Figure):
        return [f"![{item.alt or Path(item.file).stem}]({item.file})", "", f"*{item.caption}*", ""]
    claims = list(item)
    if not all(isinstance(c, Claim) for c in claims):
        raise TypeError(
            f"a report item is a str, Table, Notes, Figure, Claim or list of Claims, not {item!r}"
        )
    return [*(c.markdown() for c in claims), ""]


def _section_lines(section: Section) -> list[str]:
    lines = ["#" * section.level + " " + section.title, ""]
    for item in section.items:
        lines += _item_lines(item)
    return lines


def contents(sections: Iterable[Section], deepest: int = 3) -> list[str]:
    """The contents list: every heading down to ``deepest``, indented by level, linked."""
    return [
        "  " * (s.level - 2) + f"- [{s.title}](#{anchor(s.title)})" for s in sections if s.level <= deepest
    ]


def render(title: str, sections: Sequence[Section], intro: Sequence[str] = ()) -> str:
    """The whole document: the title, ``intro`` paragraphs, the contents list, every section."""
    lines = [f"# {title}", ""]
    for paragraph in intro:
        lines += [paragraph, ""]
    lines += ["## Contents", "", *contents(sections), ""]
    for section in sections:
        lines += _section_lines(section)
    return "\n".join(lines)
