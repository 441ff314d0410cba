"""Markdown pieces of the cards: tables, code spans, wrapped commands, links, figures."""

from __future__ import annotations

import os
import re

import yaml

from agents.cards.sources import Run
from agents.common.paths import PACKAGE_ROOT

FRACTION = re.compile(r"^(?P<value>-?[\d.]+ %) \((?P<status>met|missed)\)$")
WIDTH = 88  # of a wrapped command line


def pm(row: dict, metric: str) -> str:
    """``mean ± half-width`` of ``metric`` in a summary row, to 2 places."""
    return f"{float(row[metric]):.2f} ± {float(row[metric + '_ci95']):.2f}"


def table(header: list[str], rows: list[list], align: str | None = None) -> str:
    """A Markdown table; ``align`` a string of ``l``/``r`` per column."""
    align = align or "l" * len(header)
    sep = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(sep) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def code(value) -> str:
    """A value as inline code, as the YAML gives it (strings unquoted)."""
    text = value if isinstance(value, str) else yaml.safe_dump(value, default_flow_style=True)
    return "`" + text.strip().removesuffix("...").strip() + "`"


def fraction(cell: str, what: str, target: str) -> str:
    """A cell of "Against the oracle" (``88.5 % (missed)``) as words."""
    m = FRACTION.match(cell)
    if m is None:
        return f"{what}: {cell}"
    return f"{m['value']} of the oracle's {what} (target {target} %: {m['status']})"


def bash(cmd: str) -> str:
    """A command line wrapped before its flags, with backslash continuations."""
    lines, line = [], ""
    for word in cmd.split(" "):
        if line and word.startswith("-") and len(line) + 1 + len(word) > WIDTH - 2:
            lines.append(line)
            line = "    " + word
        else:
            line = f"{line} {word}" if line else word
    return " \\\n".join([*lines, line])


def link(run: Run, target: str) -> str:
    """``target`` (relative to the repository root) relative to the card's folder."""
    return os.path.relpath(PACKAGE_ROOT / target, run.folder).replace(os.sep, "/")
