"""agents.learning.sweep: variants parse; a 4-trial sweep runs end to end on a local 2-CPU Ray."""

from __future__ import annotations

import json
import math

import pytest

from agents.learning import sweep


def test_parse_variant():
    assert sweep.parse_variant("base:") == ("base", {})
    assert sweep.parse_variant("lr:learning_rate=3e-4,gamma=0.5") == (
        "lr",
        {"learning_rate": 3e-4, "gamma": 0.5},
    )
    for bad in ("nocolon", ":x=1", "a:b", "a b:x=1"):
        with pytest.raises(ValueError, match=r"^variant (item )?must be "):
            sweep.parse_variant(bad)


def test_trial_yaml_applies_overrides():
    doc = sweep.trial_yaml("ppo", {"gamma": 0.5}, {"cavitation": True})
    entry = doc["servo_env/ServoTuning-v1"]
    assert entry["gamma"] == 0.5
    assert entry["env_kwargs"]["cavitation"] is True
    assert entry["n_steps"] == 128  # the rest of the YAML is kept


@pytest.mark.slow
def test_four_trial_sweep_end_to_end(tmp_path, ray_local):
    # Two envs of 128 steps make the 256 steps one rollout, validated once at its end.
    rc = sweep.main(
        [
            "--out",
            str(tmp_path),
            "--seeds",
            "1,2",
            "--hp",
            "base:",
            "--hp",
            "g5:gamma=0.5",
            "--timesteps",
            "256",
            "--n-envs",
            "2",
            "--eval-freq",
            "256",
            "--max-concurrent",
            "2",
        ]
    )
    assert rc == 0
    index = json.loads((tmp_path / "sweep.json").read_text())
    assert len(index["trials"]) == 4
    for t in index["trials"]:
        run = tmp_path / t["run"]
        assert t["status"] == "ok"
        assert (run / "model.zip").is_file()
        assert (run / "config.yml").is_file()
        assert (run / "train_stats.json").is_file()
        assert isinstance(t["score"], float)
        assert math.isfinite(t["score"])  # the run's validation ran (NaN: it never did)
    assert {t["hp"].get("gamma") for t in index["trials"]} == {None, 0.5}
    # evaluate takes the whole sweep: one row per variant, its two seeds pooled.
    from agents.benchmark import evaluate

    rep = tmp_path / "rep"
    assert (
        evaluate.main(
            [
                "--sweep",
                str(tmp_path),
                "--policies",
                "fixed",
                "--scenarios",
                "val",
                "--horizon",
                "4",
                "--out",
                str(rep),
            ]
        )
        == 0
    )
    md = (rep / "results.md").read_text()
    assert "| base_default | all | 2 |" in md
    assert "| g5_default | all | 2 |" in md
    assert "Pooled runs: base_default: base_default.s1, base_default.s2" in md
