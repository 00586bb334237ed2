"""The one table formatting of the studies' Markdown outputs (README and docs tables).

- :func:`fmt`: a number in a format spec, or "—" where there is no value (None or NaN).
- :func:`table_lines` / :func:`markdown_table`: a pipe table ``| a | b |`` with a separator
  row of ``---`` (left) or ``---:`` (right-aligned) cells.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

__all__ = ["MISSING", "fmt", "markdown_table", "table_lines"]

#: What a cell without a value shows.
MISSING = "—"


def fmt(x: Any, spec: str = ".3g") -> str:
    """``format(x, spec)``, or :data:`MISSING` for None and NaN."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return MISSING
    return format(x, spec)


def _row(cells: Iterable[Any]) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def table_lines(header: Sequence[str], align: str, rows: Iterable[Sequence[Any]]) -> list[str]:
    """The lines of a Markdown table: header, separator, one line per row.

    Args:
        header: the column titles.
        align: one letter per column, ``l`` (``---``) or ``r`` (``---:``).
        rows: the cells of each row (already formatted, e.g. with :func:`fmt`).
    """
    if len(align) != len(header) or set(align) - {"l", "r"}:
        raise ValueError(f"align must be one of 'l'/'r' per column, got {align!r}")
    sep = ["---:" if a == "r" else "---" for a in align]
    return [_row(header), _row(sep), *(_row(r) for r in rows)]


def markdown_table(header: Sequence[str], align: str, rows: Iterable[Sequence[Any]]) -> str:
    """:func:`table_lines` joined, with a final newline."""
    return "\n".join(table_lines(header, align, rows)) + "\n"
