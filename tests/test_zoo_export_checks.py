"""zoo-export checks everything before it writes, then writes atomically: issue 32, item 3.

Each case is one of the issue's reproductions: a run without statistics, a truncated
``model.zip``, a zip that does not match its manifest, ``--out`` at a file, a residual
run, and a write that fails half-way.  Every refusal exits 2 with a message, leaves
``--out`` as it was, and a retry after the cause is fixed succeeds (no ``_1 exists``).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from agents.cards import __main__ as cli
from agents.cards.sources import CardError
from agents.cards.zoo import ZOO_ENV, zoo_export
from agents.learning.rl import LearnedPolicy
from agents.runs.errors import RunError

DATA = Path(__file__).resolve().parent.parent / "agents" / "data"


def _copy(folder: str, dst: Path) -> Path:
    shutil.copytree(DATA / folder, dst, ignore=shutil.ignore_patterns("*.png", "README.md"))
    return dst


def _refused(argv, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        cli.main(["zoo-export", *argv])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def _tree(path: Path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*")) if path.exists() else []


def test_a_run_without_statistics_is_refused_before_any_file(tmp_path, capsys):
    run = _copy("ppo/s1", tmp_path / "run")
    (run / "vecnormalize.npz").unlink()
    out = tmp_path / "zoo"
    assert "statistics" in _refused([str(run), "--out", str(out)], capsys)
    assert not out.exists()
    shutil.copy(DATA / "ppo/s1/vecnormalize.npz", run)  # fixed: the retry is experiment 1
    assert cli.main(["zoo-export", str(run), "--out", str(out)]) == 0
    assert (out / "ppo" / f"{ZOO_ENV}_1" / ZOO_ENV / "vecnormalize.pkl").is_file()


def test_a_truncated_zip_is_refused_with_exit_2(tmp_path, capsys):
    run = _copy("ppo/s1", tmp_path / "run")
    raw = (run / "model.zip").read_bytes()
    (run / "model.zip").write_bytes(raw[: len(raw) // 2])
    out = tmp_path / "zoo"
    assert "model.zip" in _refused([str(run), "--out", str(out)], capsys)
    assert not out.exists()


def test_a_zip_that_does_not_match_its_manifest_is_refused_as_evaluate_refuses_it(tmp_path, capsys):
    run = _copy("ppo_rig/s2", tmp_path / "run")
    shutil.copy(DATA / "ppo_rig/s3/model.zip", run / "model.zip")  # another seed's zip
    with pytest.raises(RunError, match="does not match its manifest"):
        LearnedPolicy.load(run / "model.zip")
    out = tmp_path / "zoo"
    assert "does not match its manifest" in _refused([str(run), "--out", str(out)], capsys)
    assert not out.exists()


def test_out_at_a_file_is_refused(tmp_path, capsys):
    out = tmp_path / "file"
    out.write_text("mine")
    assert "--out" in _refused([str(DATA / "ppo/s1"), "--out", str(out)], capsys)
    assert "--out" in _refused([str(DATA / "ppo/s1"), "--out", str(out / "below")], capsys)
    assert out.read_text() == "mine"


def test_a_residual_run_is_refused_with_the_reason(tmp_path, capsys):
    out = tmp_path / "zoo"
    for folder in ("residual_mpc/s1", "student_mpc/s1"):
        err = _refused([str(DATA / folder), "--out", str(out)], capsys)
        assert "residual run" in err
        assert "ResidualTuning" in err
    assert not out.exists()


def test_a_write_that_fails_half_way_leaves_no_experiment(tmp_path, monkeypatch):
    out = tmp_path / "zoo"
    real = Path.write_bytes
    calls = []

    def fail_second(self, data):
        calls.append(self)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", fail_second)
    with pytest.raises(CardError, match="No space left"):
        zoo_export(DATA / "ppo/s1", out)
    monkeypatch.undo()
    assert _tree(out) == ["ppo"]  # no experiment, no hidden half-built one
    written = zoo_export(DATA / "ppo/s1", out)
    assert written["log"] == out / "ppo" / f"{ZOO_ENV}_1"
    assert _tree(out / "ppo") == [
        f"{ZOO_ENV}_1",
        f"{ZOO_ENV}_1/{ZOO_ENV}",
        f"{ZOO_ENV}_1/{ZOO_ENV}.zip",
        f"{ZOO_ENV}_1/{ZOO_ENV}/args.yml",
        f"{ZOO_ENV}_1/{ZOO_ENV}/config.yml",
        f"{ZOO_ENV}_1/{ZOO_ENV}/vecnormalize.pkl",
    ]
