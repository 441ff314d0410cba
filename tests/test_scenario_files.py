"""Scenario files: a corrupt-file suite for load_scenarios, strict and atomic save_scenarios.

Every malformation must raise one ``ValueError`` that names the file, the scenario's
index (where there is one) and the field; a failed save must leave the old file whole.
"""

from __future__ import annotations

import copy
import json
import math
import re

import pytest

import servo_env.common.fileio as fileio
from servo_env.scenarios.file import load_scenarios, save_scenarios
from servo_env.scenarios.generators import RandomScenarios
from servo_env.scenarios.scenario import Scenario


@pytest.fixture
def good(tmp_path):
    scs = RandomScenarios(waveform=("sine", "square", "two_step")).sample_many(
        3, seed=1, duration=4.0, dt=0.1
    )
    path = tmp_path / "set.json"
    save_scenarios(path, scs, meta={"purpose": "test"})
    return path, scs, json.loads(path.read_text())


def _write(path, doc):
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))


def _edit(doc, i, **change):
    d = copy.deepcopy(doc)
    for k, v in change.items():
        if v is _DELETE:
            del d["scenarios"][i][k]
        else:
            d["scenarios"][i][k] = v
    return d


_DELETE = object()


def test_round_trip_is_strict_json(good):
    path, scs, _ = good
    assert load_scenarios(path) == scs
    json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict {c}"))


@pytest.mark.parametrize(
    ("top", "match"),
    [
        ([], "top level must be a JSON object"),
        (5, "top level must be a JSON object"),
        ('"scenarios"', "top level must be a JSON object"),  # raw JSON text: a string
        ({"format": 1}, r"missing \['scenarios'\]"),
        ({"scenarios": []}, r"missing \['format'\]"),
        ({"format": 1, "scenarios": [], "extra": 1}, r"unknown \['extra'\]"),
        ({"format": 1, "scenarios": {}}, "'scenarios' must be a list"),
        ({"format": 1, "scenarios": [], "meta": []}, "'meta' must be an object"),
    ],
)
def test_malformed_top_level(tmp_path, top, match):
    path = tmp_path / "bad.json"
    _write(path, top)
    with pytest.raises(ValueError, match=match) as e:
        load_scenarios(path)
    assert str(path) in str(e.value)


@pytest.mark.parametrize("fmt", ["1", 1.0, True, 2, 0, None, [1]])
def test_format_must_be_exactly_the_integer_1(tmp_path, fmt):
    path = tmp_path / "bad.json"
    _write(path, {"format": fmt, "scenarios": []})
    with pytest.raises(ValueError, match="'format' must be the integer 1") as e:
        load_scenarios(path)
    msg = str(e.value)
    assert str(path) in msg
    assert "'format' must be the integer 1" in msg
    assert "has format 1; this code reads 1" not in msg
    assert repr(fmt) in msg
    assert type(fmt).__name__ in msg


@pytest.mark.parametrize(
    ("i", "change", "field"),
    [
        (1, {"duration": "20"}, "duration"),
        (0, {"duration": _DELETE}, "duration"),
        (2, {"temp_values": _DELETE}, "temp_values"),
        (1, {"colour": "red"}, "colour"),
        (0, {"times": "0"}, "times"),
        (0, {"times": []}, "times"),
        (2, {"v_off": [0.1, "0.2"]}, "v_off"),
        (1, {"w": True}, "w"),
        (1, {"phase": None}, "phase"),
        (0, {"waveform": 5}, "waveform"),
        (0, {"waveform": "triangle"}, "waveform"),
        (2, {"name": 3}, "name"),
        (1, {"duration": -1.0}, "duration"),
        (2, {"v_amp": [-0.1] * 8}, "v_amp"),
        (0, {"temp_values": [130.0] * 3}, "temperature"),
    ],
)
def test_malformed_scenario_names_file_index_and_field(good, i, change, field):
    path, _scs, doc = good
    if "v_amp" in change:
        change = {"v_amp": [-0.1] * len(doc["scenarios"][i]["v_amp"])}
    if "temp_values" in change and change["temp_values"] is not _DELETE:
        change = {"temp_values": [130.0] * len(doc["scenarios"][i]["temp_values"])}
    _write(path, _edit(doc, i, **change))
    with pytest.raises(ValueError, match=re.escape(f"scenario file {path}, scenario {i}: ")) as e:
        load_scenarios(path)
    msg = str(e.value)
    assert msg.startswith(f"scenario file {path}, scenario {i}: "), msg
    assert field in msg, msg


def test_scenario_entry_that_is_not_an_object(good):
    path, _, doc = good
    doc["scenarios"][1] = [1, 2, 3]
    _write(path, doc)
    with pytest.raises(ValueError, match=re.escape(f"{path}, scenario 1: scenario must be a dict")):
        load_scenarios(path)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "not a strict UTF-8 JSON document"),
        ('{"format": 1, ', "not a strict UTF-8 JSON document"),
        ('{"format": 1, "scenarios": [], "meta": {"x": NaN}}', "NaN is not strict JSON"),
        ('{"format": 1, "scenarios": [], "meta": {"x": Infinity}}', "Infinity is not strict JSON"),
    ],
)
def test_not_strict_json(tmp_path, text, match):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_scenarios(path)


def test_not_utf8_and_directory(tmp_path):
    path = tmp_path / "bad.json"
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(ValueError, match="not a strict UTF-8 JSON document"):
        load_scenarios(path)
    with pytest.raises(ValueError, match="is a directory"):
        load_scenarios(tmp_path)
    with pytest.raises(FileNotFoundError):
        load_scenarios(tmp_path / "missing.json")


def test_nan_in_meta_refused_and_nothing_written(good):
    path, scs, _ = good
    old = path.read_bytes()
    for meta in ({"x": math.nan}, {"x": [1.0, math.inf]}, {"x": object()}, {1: {2: set()}}):
        with pytest.raises(
            ValueError, match=f"scenario file {re.escape(str(path))}: meta must be strict JSON"
        ):
            save_scenarios(path, scs, meta=meta)
        assert path.read_bytes() == old
    with pytest.raises(ValueError, match="meta must be None or a dict"):
        save_scenarios(path, scs, meta=[1])
    with pytest.raises(ValueError, match="scenario 1 is not a Scenario"):
        save_scenarios(path, [scs[0], scs[1].to_dict()])
    assert path.read_bytes() == old
    assert sorted(p.name for p in path.parent.iterdir()) == ["set.json"]


@pytest.mark.parametrize("where", ["write", "fsync", "replace"])
def test_failed_save_keeps_the_old_file(good, monkeypatch, where):
    """A disk that fills mid-write (or a failing fsync/rename) must not destroy the old set."""
    path, scs, _ = good
    old = path.read_bytes()
    if where == "write":
        real = fileio.Path.write_text

        def half(self, text, *a, **k):
            real(self, text[: len(text) // 2], *a, **k)
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(fileio.Path, "write_text", half)
    else:

        def boom(*a, **k):
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(fileio.os, where, boom)
    with pytest.raises(OSError, match="No space left"):
        save_scenarios(path, scs[:1], meta={"new": True})
    monkeypatch.undo()
    assert path.read_bytes() == old
    assert load_scenarios(path) == scs
    assert sorted(p.name for p in path.parent.iterdir()) == ["set.json"]


def test_scenario_constructor_refuses_strings():
    base = Scenario.constant().to_dict()
    for k, v in (
        ("duration", "20"),
        ("times", "0"),
        ("v_off", ["0.15"]),
        ("w", "0.5"),
        ("waveform", 1),
        ("name", None),
        ("hold", True),
    ):
        with pytest.raises(ValueError, match=k):
            Scenario(**{**base, k: v})
