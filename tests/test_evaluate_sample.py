"""``evaluate.py --episodes``: a sample of a set's episodes gives the whole run's rows."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from agents.benchmark import evaluate
from agents.common.arguments import parse_episodes


def _rows(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_parse_episodes():
    assert parse_episodes("0:48:4", 48) == list(range(0, 48, 4))
    assert parse_episodes("3:6", 48) == [3, 4, 5]
    assert parse_episodes("2,7,47", 48) == [2, 7, 47]
    for bad, why in [
        ("0:49", r"in \[0, 47\]; \[48\] are outside"),
        ("-1,3", r"in \[0, 47\]; \[-1\] are outside"),
        ("5:1", "distinct, increasing"),
        ("1,1", "distinct, increasing"),
        ("3,2", "distinct, increasing"),
        ("0:10:0", "STEP >= 1"),
        ("a", "START:STOP"),
        ("1:2:3:4", "START:STOP"),
    ]:
        with pytest.raises(ValueError, match=why):
            parse_episodes(bad, 48)


@pytest.mark.parametrize(
    ("argv", "msg"),
    [
        (["--episodes", "0:99"], r"--episodes: '0:99' must name distinct, increasing episodes"),
        (["--episodes", "1,3", "--episode", "2"], r"--episode 2 is not among --episodes 1,3"),
    ],
)
def test_a_bad_sample_is_refused_before_out_exists(tmp_path, capsys, argv, msg):
    out = tmp_path / "rep"
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--policies", "fixed", "--scenarios", "val", "--out", str(out), *argv])
    assert e.value.code == 2
    assert msg.replace("\\", "") in capsys.readouterr().err.replace("\\", "")
    assert not out.exists()


def test_a_sample_gives_the_whole_runs_rows(tmp_path):
    """Each sampled episode keeps its scenario, seed and index: its rows are the whole run's."""
    common = ["--policies", "fixed,zone-table", "--scenarios", "val", "--horizon", "6"]
    assert evaluate.main([*common, "--no-figures", "--out", str(tmp_path / "all")]) == 0
    argv = [*common, "--episodes", "1,4,6", "--episode", "4", "--out", str(tmp_path / "s")]
    assert evaluate.main(argv) == 0
    whole = {(r["label"], r["episode"]): r for r in _rows(tmp_path / "all" / "episodes.csv")}
    sample = _rows(tmp_path / "s" / "episodes.csv")
    assert [r["episode"] for r in sample] == ["1", "4", "6"] * 2
    assert all(whole[(r["label"], r["episode"])] == r for r in sample)
    # the sample's table is over its own episodes, and its figures are drawn
    fixed = [r for r in _rows(tmp_path / "s" / "results.csv") if r["policy"] == "fixed"]
    assert [r["episodes"] for r in fixed] == ["3"]  # the validation set: one group
    assert (tmp_path / "s" / "traces.png").is_file()
    assert not list((tmp_path / "all").glob("*.png"))
    assert "**Sample**: episodes `1,4,6`" in (tmp_path / "s" / "results.md").read_text()
    mean = np.mean([float(r["episode_reward"]) for r in sample if r["label"] == "fixed"])
    assert float(fixed[-1]["episode_reward"]) == pytest.approx(mean, abs=1e-4)
