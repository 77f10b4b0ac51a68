"""Results as rich tables: a row per dict, a column per key."""
from __future__ import annotations

from rich.markup import escape
from rich.table import Table


def results_table(title: str, rows: list[dict]) -> Table:
    """A rich Table titled ``title`` with a column per key of ``rows[0]`` (columns holding any number
    right-aligned, text left-aligned) and a line per row; floats are shown to 3 decimals. Title, keys and values
    are shown as written, never read as rich markup (``[s]`` is a unit, not strike-through)."""
    if not isinstance(rows, (list, tuple)) or not rows or not all(isinstance(row, dict) for row in rows):
        raise ValueError(f"rows must be a non-empty list of dicts, got {rows!r}")
    keys = list(rows[0])
    for i, row in enumerate(rows):
        if list(row) != keys:
            raise ValueError(f"rows[{i}] has the keys {list(row)}, but rows[0] has {keys}: every row needs the same")
    table = Table(title=escape(title))
    for key in keys:
        numeric = any(isinstance(row[key], (int, float)) and not isinstance(row[key], bool) for row in rows)
        table.add_column(escape(key), justify="right" if numeric else "left")
    for row in rows:
        table.add_row(*(escape(f"{v:.3f}" if isinstance(v, float) else str(v)) for v in row.values()))
    return table
