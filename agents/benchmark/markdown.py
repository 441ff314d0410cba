"""The Markdown reports of the benchmark (``results.md``), read back into tables."""

from __future__ import annotations


def md_tables(text: str) -> tuple[dict[str, list[list[str]]], list[str]]:
    """The tables of a Markdown report and the lines after its last table (its notes).

    ``{section heading: rows of cells, header first}``: the first table of each ``## ``
    section (the leading one under ``""``), a second one under ``"heading (2)"``.
    """
    tables: dict[str, list[list[str]]] = {}
    section, rows = "", None
    notes: list[str] = []
    for line in text.splitlines():
        if line.startswith("## "):
            section, rows = line[3:].strip(), None
            notes = []
            continue
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if rows is None:
                rows = tables.setdefault(section, [])
                if rows:  # a second table in the section: keep it under a numbered key
                    k = 2
                    while f"{section} ({k})" in tables:
                        k += 1
                    rows = tables.setdefault(f"{section} ({k})", [])
            if not all(set(c) <= set("-:") for c in cells):
                rows.append(cells)
            notes = []
        else:
            rows = None
            if line.strip():
                notes.append(line.strip())
    return tables, notes


def find_row(rows: list[list[str]], **cells: str) -> dict[str, str] | None:
    """The first row whose cells match ``cells`` by header, as ``{header: cell}``, or None.

    ``rows``: a table, header first; ``cells``: ``policy="ppo", group="all"``.  By
    header, not position: a report's table may gain a column (the gap table's ``uses``).
    """
    for r in rows[1:]:
        row = dict(zip(rows[0], r, strict=False))
        if all(row.get(h) == v for h, v in cells.items()):
            return row
    return None
