"""step-student: step-oracle's labels, the scorer's fit, the tuner's run folder and CLI."""

import json

import numpy as np
import pytest
import torch
import yaml

from agents.baselines.tracking import GRID, StepOracle
from agents.benchmark import tracking
from agents.common.settings import tracking_options
from agents.common.tracking_episodes import VAL_SEED0, run_tuner
from agents.learning import step_dagger
from agents.learning.step_student import FrameStack, GridScorer, StepStudent

SEEDS = range(VAL_SEED0, VAL_SEED0 + 3)
SPREAD = tracking_options("spread")


@pytest.fixture(scope="module")
def oracle_round():
    """Round 0 on three validation episodes of the spread: step-oracle's behaviour."""
    return step_dagger.label_episodes(SEEDS, SPREAD, None, frames=2)


def test_round_zero_is_step_oracle_and_labels_are_its_previews(oracle_round):
    x, y, ret = oracle_round
    # Following the labels' argmax is step-oracle itself, so the returns are its own.
    np.testing.assert_array_equal(ret, run_tuner(StepOracle(), SEEDS, SPREAD)["return"])
    assert x.shape == (200 * 3, 2 * 66)
    assert y.shape == (200 * 3, len(GRID))
    assert np.isfinite(y).all()
    assert (y <= 0).all()
    # the grid's tunings differ: a label row is not constant
    assert (y.max(axis=1) - y.min(axis=1)).mean() > 0.1


def test_frame_stack_keeps_the_newest_last_and_restarts_an_episode():
    st = FrameStack(3)
    a = st.push(np.array([[1.0], [2.0]]))
    np.testing.assert_array_equal(a, [[1, 1, 1], [2, 2, 2]])
    b = st.push(np.array([[3.0], [4.0]]), np.array([False, True]))
    np.testing.assert_array_equal(b, [[1, 1, 3], [4, 4, 4]])
    with pytest.raises(ValueError, match=r"frames must be an integer in \[1, 64\]"):
        FrameStack(0)


def test_the_fit_learns_the_ranking_of_its_own_samples(oracle_round):
    x, y, _ = oracle_round
    torch.manual_seed(0)
    scorer = GridScorer(x.shape[1], y.shape[1], width=128)
    scorer.set_scaling(x)
    student = StepStudent(scorer, 2)
    regret0 = (y.max(1) - y[np.arange(len(y)), student.choose(x)]).mean()
    loss = step_dagger.fit(scorer, x, y, epochs=40, batch=128, lr=1e-3, seed=0)
    regret = (y.max(1) - y[np.arange(len(y)), student.choose(x)]).mean()
    # the centred labels have unit variance: an untrained scorer's loss is about 1
    assert loss < 0.2
    assert regret < 0.3 * regret0


def test_a_saved_run_loads_the_same_tuner_from_arrays_only(tmp_path, oracle_round):
    x, y, _ = oracle_round
    scorer = GridScorer(x.shape[1], y.shape[1], width=32, layers=1)
    scorer.set_scaling(x)
    student = StepStudent(scorer, 2)
    npz = student.save(tmp_path)
    with np.load(npz, allow_pickle=False) as z:  # no object arrays
        assert "grid" in z.files
    again = StepStudent.load(npz)
    np.testing.assert_array_equal(again.scores(x), student.scores(x))
    assert json.loads((tmp_path / "model.json").read_text())["frames"] == 2
    # through the tracking benchmark's loader, as NAME.sK=PATH
    rec = tracking.learned(f"mine.s1={npz}", 2, SPREAD)["mine"]
    alone = run_tuner(StepStudent.load(tmp_path), range(tracking.SEED0, tracking.SEED0 + 2), SPREAD)
    np.testing.assert_array_equal(rec["return"][0], alone["return"])


def test_a_folder_without_a_run_and_a_wrong_grid_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"no model\.npz and model\.json"):
        StepStudent.load(tmp_path)
    with pytest.raises(ValueError, match="the scorer has 3 outputs, the grid 42 cells"):
        StepStudent(GridScorer(4, 3), 1)


def test_the_command_line_refuses_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit):
        step_dagger.main(["--seed", "60", "--out", str(tmp_path / "r")])
    assert "--seed must be in [1, 59]" in capsys.readouterr().err
    bad = tmp_path / "bad.yml"
    bad.write_text("servo_env/ServoTracking-v0:\n  frames: 8\n")
    with pytest.raises(SystemExit):
        step_dagger.main(["--out", str(tmp_path / "r"), "--conf-file", str(bad)])
    assert "missing" in capsys.readouterr().err


def test_the_shipped_config_loads():
    cfg = step_dagger.load_config()
    assert cfg["env_kwargs"] == SPREAD
    assert cfg["frames"] >= 1
    assert cfg["rounds"] >= 2


def test_the_label_floor_is_optional_and_checked(tmp_path):
    cfg = step_dagger.load_config()
    path = tmp_path / "c.yml"
    path.write_text(yaml.safe_dump({"servo_env/ServoTracking-v0": {**cfg, "label_floor": 1.0}}))
    assert step_dagger.load_config(path)["label_floor"] == 1.0
    path.write_text(yaml.safe_dump({"servo_env/ServoTracking-v0": {**cfg, "label_floor": -1.0}}))
    with pytest.raises(ValueError, match="label_floor must be a positive float"):
        step_dagger.load_config(path)


def test_a_label_floor_fits_the_clipped_labels(oracle_round):
    x, y, _ = oracle_round
    a, b = (GridScorer(x.shape[1], y.shape[1], width=16, layers=1) for _ in range(2))
    b.load_state_dict(a.state_dict())
    clipped = np.maximum(y, y.max(axis=1, keepdims=True) - 0.5)
    la = step_dagger.fit(a, x, y, epochs=2, batch=256, lr=1e-3, seed=0, label_floor=0.5)
    lb = step_dagger.fit(b, x, clipped, epochs=2, batch=256, lr=1e-3, seed=0)
    assert la == lb
    assert (clipped.max(axis=1) - clipped.min(axis=1)).max() <= 0.5 + 1e-6


def test_a_run_folder_holds_its_best_round_and_its_command_line(tmp_path):
    cfg = step_dagger.load_config()
    cfg.update(rounds=2, episodes=2, epochs=1, refit_epochs=1, eval_episodes=2, width=16)
    conf = tmp_path / "c.yml"
    conf.write_text(yaml.safe_dump({"servo_env/ServoTracking-v0": cfg}))
    out = tmp_path / "run"
    args = ["--seed", "3", "--out", str(out), "--conf-file", str(conf), "--no-progress"]
    assert step_dagger.main(args) == 0
    stats = json.loads((out / "train_stats.json").read_text())
    assert [r["samples"] for r in stats["rounds"]] == [400, 800]
    assert yaml.safe_load((out / "args.yml").read_text())["seed"] == 3
    assert yaml.safe_load((out / "config.yml").read_text())["servo_env/ServoTracking-v0"] == cfg
    # the saved model is the best round's: it earns that round's validation return again
    best = stats["rounds"][stats["best_round"]]["validation_return"]
    assert step_dagger.validate(StepStudent.load(out), SPREAD, 2) == best
    steps, ret = tracking.validation_history(out / "model.npz")  # the benchmark's figure
    np.testing.assert_array_equal(steps, [400, 800])
    assert ret[stats["best_round"]] == best
    with pytest.raises(SystemExit):  # a folder that holds a model is not overwritten
        step_dagger.main(args)
