"""One small table that renders the text, markdown and CSV forms of every results table.

>>> t = Table([Column("controller"), Column("rmse", unit="rad")], [{"controller": "uaic", "rmse": 4.4e-4}])
>>> print(t.markdown())
| controller | rmse [rad] |
| --- | --- |
| uaic | 0.00044 |
>>> print(t.csv(), end="")
controller,rmse
uaic,0.00044
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Column", "Table", "format_number"]


def format_number(value: Any, digits: int = 4) -> str:
    """``digits`` significant digits; ``nan``/``inf`` spelled out; anything else as ``str``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        return str(value)
    x = float(value)
    return f"{x}" if not math.isfinite(x) else f"{x:.{digits}g}"


@dataclass(frozen=True)
class Column:
    """A column: its key in the rows, its heading (default: the key) and its unit.

    ``format`` renders a cell for the text and markdown forms (default: 4 significant
    digits); the CSV form always writes the full value (``repr`` of a float)."""

    key: str
    title: str | None = None
    unit: str = ""
    format: Callable[[Any], str] = format_number

    @property
    def heading(self) -> str:
        title = self.key if self.title is None else self.title
        return f"{title} [{self.unit}]" if self.unit else title


def _csv_cell(value: Any) -> str:
    if isinstance(value, float) or hasattr(value, "dtype"):
        return repr(float(value))
    text = str(value)
    return f'"{text}"' if "," in text or '"' in text else text


class Table:
    """Rows (mappings from column key to value) under columns, with an optional title."""

    def __init__(self, columns: Sequence[Column], rows: Iterable[Mapping[str, Any]], title: str = ""):
        self.columns = tuple(columns)
        self.rows = [dict(row) for row in rows]
        self.title = title
        keys = {c.key for c in self.columns}
        for i, row in enumerate(self.rows):
            missing = keys - set(row)
            if missing:
                raise KeyError(f"table '{title}' row {i} has no value for column(s) {sorted(missing)}")

    def _cells(self) -> list[list[str]]:
        return [[c.format(row[c.key]) for c in self.columns] for row in self.rows]

    def text(self) -> str:
        """Aligned plain text: the first column left-aligned, the others right-aligned."""
        head = [c.heading for c in self.columns]
        body = self._cells()
        widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]

        def line(cells: list[str]) -> str:
            first = cells[0].ljust(widths[0])
            return "  ".join([first, *(cell.rjust(w) for cell, w in zip(cells[1:], widths[1:]))])

        lines = [self.title] if self.title else []
        return "\n".join([*lines, line(head), *(line(r) for r in body)])

    def markdown(self) -> str:
        """A GitHub-flavoured markdown table (the title is left to the caller's heading)."""
        lines = [
            "| " + " | ".join(c.heading for c in self.columns) + " |",
            "|" + " --- |" * len(self.columns),
        ]
        lines += ["| " + " | ".join(r) + " |" for r in self._cells()]
        return "\n".join(lines)

    def csv(self) -> str:
        """CSV with the column keys as its header and full-precision numbers."""
        lines = [",".join(c.key for c in self.columns)]
        lines += [",".join(_csv_cell(row[c.key]) for c in self.columns) for row in self.rows]
        return "\n".join(lines) + "\n"
