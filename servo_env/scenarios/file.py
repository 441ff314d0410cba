"""Scenario files: a set of scenarios as strict JSON, read strictly and written atomically.

Layout: ``{"format": 1, "meta": {...}, "scenarios": [Scenario.to_dict(), ...]}``.
:func:`load_scenarios` refuses every malformation with one ``ValueError`` naming
the file, the scenario's index and the field; :func:`save_scenarios` writes strict
JSON (no NaN or inf) through ``fileio.atomic_write``, so that a failed save leaves
the previous file whole.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import Any, NoReturn

from servo_env.common.fileio import atomic_write_text
from servo_env.scenarios.scenario import SCENARIO_FORMAT, Scenario

_TOP_KEYS = ("format", "meta", "scenarios")


def save_scenarios(
    path: str | PathLike[str], scenarios: Sequence[Scenario], meta: dict[str, Any] | None = None
) -> None:
    """Write a scenario set to a JSON file (``format``, ``meta``, ``scenarios``), atomically.

    The file is strict JSON (``meta`` with a NaN or inf, or anything JSON cannot
    hold, raises ``ValueError`` and writes nothing) and is replaced only once the
    new one is complete (``fileio.atomic_write``): a failed save leaves an existing
    file as it was.
    """
    path = Path(path)
    scenarios = list(scenarios)
    bad = [i for i, s in enumerate(scenarios) if not isinstance(s, Scenario)]
    if bad:
        raise ValueError(
            f"scenario file {path}: scenario {bad[0]} is not a Scenario "
            f"({type(scenarios[bad[0]]).__name__})"
        )
    if meta is not None and not isinstance(meta, dict):
        raise ValueError(
            f"scenario file {path}: meta must be None or a dict; got {type(meta).__name__}"
        )
    doc = {
        "format": SCENARIO_FORMAT,
        "meta": meta or {},
        "scenarios": [s.to_dict() for s in scenarios],
    }
    try:
        text = json.dumps(doc, indent=1, allow_nan=False)
    except (ValueError, TypeError) as e:
        raise ValueError(
            f"scenario file {path}: meta must be strict JSON (finite numbers, "
            f"strings, lists, dicts with string keys): {e}"
        ) from None
    atomic_write_text(path, text)


def _no_constant(name: str) -> NoReturn:
    raise ValueError(f"{name} is not strict JSON")


def load_scenarios(path: str | PathLike[str]) -> list[Scenario]:
    """Read a scenario set written by :func:`save_scenarios`.

    Every malformation -- not JSON, a top level other than a dict with ``format``
    (exactly the integer 1), ``scenarios`` (a list) and optional ``meta`` (a dict),
    a scenario with a missing, extra, mistyped or invalid field -- raises one
    ``ValueError`` naming the file, the scenario's index and the field.  A
    directory is refused with ``ValueError``; a missing file raises
    ``FileNotFoundError``.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"scenario file {path} is a directory, not a scenario file")
    data = path.read_bytes()
    try:
        doc = json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError) as e:
        raise ValueError(f"scenario file {path} is not a strict UTF-8 JSON document: {e}") from None
    if not isinstance(doc, dict):
        raise ValueError(
            f"scenario file {path}: the top level must be a JSON object with keys "
            f"{list(_TOP_KEYS)}; got {type(doc).__name__}"
        )
    extra = [k for k in doc if k not in _TOP_KEYS]
    missing = [k for k in ("format", "scenarios") if k not in doc]
    if missing or extra:
        raise ValueError(
            f"scenario file {path}: top-level keys must be 'format', 'scenarios' "
            f"and optionally 'meta'; missing {missing}, unknown {extra}"
        )
    fmt = doc["format"]
    if type(fmt) is not int or fmt != SCENARIO_FORMAT:
        raise ValueError(
            f"scenario file {path}: 'format' must be the integer "
            f"{SCENARIO_FORMAT}, the only version this code reads; got {fmt!r} "
            f"({type(fmt).__name__})"
        )
    if not isinstance(doc.get("meta", {}), dict):
        raise ValueError(
            f"scenario file {path}: 'meta' must be an object; got {type(doc['meta']).__name__}"
        )
    items = doc["scenarios"]
    if not isinstance(items, list):
        raise ValueError(
            f"scenario file {path}: 'scenarios' must be a list; got {type(items).__name__}"
        )
    out = []
    for i, d in enumerate(items):
        try:
            out.append(Scenario.from_dict(d))
        except ValueError as e:
            raise ValueError(f"scenario file {path}, scenario {i}: {e}") from None
    return out
