"""``python -m agents.cards``: a shipped folder with a missing or broken file (issue 32).

Reproductions: a missing ``train_stats.json`` (``FileNotFoundError``) or a corrupt
``evaluations.npz`` (``RunError``) was a traceback, exit code 1, the same as ``--check``'s
"out of date".  Each is now exit code 2 with the file's name, for ``--check`` and for the
writer, and nothing is written.  The folder is a copy of ``agents/data/ppo/s1`` under a
stand-in package root (well under a second each).
"""

from __future__ import annotations

import shutil

import pytest

from agents.cards import __main__ as cards
from agents.cards import sources
from agents.common.paths import DATA, PACKAGE_ROOT

REL = (DATA / "ppo" / "s1").relative_to(PACKAGE_ROOT)


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A copy of the shipped ``ppo/s1`` at its own place under a stand-in package root."""
    copy = tmp_path / REL
    shutil.copytree(PACKAGE_ROOT / REL, copy)
    monkeypatch.setattr(sources, "PACKAGE_ROOT", tmp_path)
    monkeypatch.setattr(cards, "shipped_folders", lambda: [copy])
    return copy


def _damage_stats_missing(f):
    (f / "train_stats.json").unlink()


def _damage_stats_cut(f):
    (f / "train_stats.json").write_text('{"seconds": 10')


def _damage_stats_keys(f):
    (f / "train_stats.json").write_text('{"seconds": 10}')


def _damage_history(f):
    (f / "evaluations.npz").write_bytes(b"PK\x03\x04 not a zip at all")


CASES = {
    "no train_stats": (_damage_stats_missing, "train_stats.json is not a readable training"),
    "cut train_stats": (_damage_stats_cut, "train_stats.json is not a readable training"),
    "train_stats keys": (_damage_stats_keys, "timesteps, steps_per_second missing"),
    "corrupt evaluations": (_damage_history, "evaluations.npz is not a readable history"),
}


def test_the_intact_copy_reads(folder):
    run = sources.read_run_folder(folder, cards.benchmarks())
    assert run.stats["timesteps"] == 2203648
    assert run.history is not None


@pytest.mark.parametrize("argv", [["--check"], []], ids=["check", "write"])
@pytest.mark.parametrize("case", list(CASES))
def test_a_broken_file_is_refused_by_name(folder, capsys, case, argv):
    damage, needle = CASES[case]
    damage(folder)
    before = sorted(p.name for p in folder.iterdir())
    assert cards.main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert str(folder) in err
    assert sorted(p.name for p in folder.iterdir()) == before
