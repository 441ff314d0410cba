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


MAX_BYTES = 64 << 20  # a scenario takes about 500 bytes: 10^5 of them fit


def load_scenarios(path: str | PathLike[str]) -> list[Scenario]:
    """Read a scenario set written by :func:`save_scenarios` (:func:`read_scenario_set`)."""
    return read_scenario_set(path)[0]


def read_scenario_set(path: str | PathLike[str]) -> tuple[list[Scenario], dict[str, Any]]:
    """The scenarios and the ``meta`` of a file written by :func:`save_scenarios`.

    Every malformation -- not JSON, a top level other than a dict with ``format``
    (exactly the integer 1), ``scenarios`` (a non-empty list) and optional ``meta``
    (a dict), a scenario with a missing, extra, mistyped or invalid field, nesting
    deeper than Python's parser takes -- raises one ``ValueError`` naming the file,
    the scenario's index and the field.  So does anything but a regular file (a
    directory, a FIFO, a device: never read) and a file over :data:`MAX_BYTES`; a
    missing file raises ``FileNotFoundError``.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"scenario file {path} does not exist")
    if not path.is_file():
        kind = "a directory" if path.is_dir() else "not a regular file"
        raise ValueError(f"scenario file {path} is {kind}, not a scenario file")
    with open(path, "rb") as f:
        data = f.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise ValueError(f"scenario file {path} is larger than {MAX_BYTES} bytes")
    try:
        doc = json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError) as e:
        raise ValueError(f"scenario file {path} is not a strict UTF-8 JSON document: {e}") from None
    except RecursionError:
        raise ValueError(f"scenario file {path} is nested too deeply for a scenario set") from None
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
    if not items:
        raise ValueError(f"scenario file {path}: 'scenarios' is empty (a set needs one or more)")
    out = []
    for i, d in enumerate(items):
        try:
            out.append(Scenario.from_dict(d))
        except ValueError as e:
            raise ValueError(f"scenario file {path}, scenario {i}: {e}") from None
    return out, dict(doc.get("meta", {}))
