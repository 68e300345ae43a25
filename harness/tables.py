"""The one text-table formatter: every printed table (compare, campaign, validate) is this."""

from __future__ import annotations

from collections.abc import Sequence


def text_table(rows: Sequence[Sequence[str]], *, numbers_right: bool = True) -> str:
    """Columns two spaces apart, a dashed rule under the header row (rows[0]).

    Args:
      rows: the header, then the rows; every row has the header's length.
      numbers_right: right-align every column but the first (they hold numbers); False aligns
        all left (they hold words).
    """
    widths = [max(len(row[c]) for row in rows) for c in range(len(rows[0]))]

    def line(row: Sequence[str]) -> str:
        cells = [cell.ljust(w) if c == 0 or not numbers_right else cell.rjust(w)
                 for c, (cell, w) in enumerate(zip(row, widths, strict=True))]
        return "  ".join(cells).rstrip()

    lines = [line(row) for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
