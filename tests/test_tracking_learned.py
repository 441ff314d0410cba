"""A learned tuner of ServoTracking-v0: trainer, run folder, the benchmark's runners."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from agents.baselines.tracking import HeldTuning
from agents.benchmark import tracking
from agents.common.tracking_episodes import VAL_SEED0, run_policy, run_tuner
from agents.learning import tracking as trainer
from agents.learning.rl import LearnedPolicy
from agents.runs.errors import RunError
from servo_env import ENV_ID, TRACKING_ID


class _Held:
    """A stand-in for a LearnedPolicy that holds one tuning (no wrappers)."""

    env_kwargs: dict = {}  # noqa: RUF012

    def __init__(self, x0, p_r):
        self.x0, self.p_r = x0, p_r
        self.action = None

    def wrap(self, venv):
        self.action = np.asarray(venv.interface.actions.action(self.x0, self.p_r), np.float32)
        return venv

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.broadcast_to(self.action, (len(obs), 2)).copy(), None


def test_both_runners_give_one_tuning_the_same_episodes():
    # The SB3 VecEnv (learned tuners) and the Gymnasium vector env (the rest) draw
    # episode i from seed seed0 + i alike: the benchmark's pairs are the same episodes.
    a = run_tuner(HeldTuning(0.6, 0.05), range(VAL_SEED0, VAL_SEED0 + 3), {})
    b = run_policy(_Held(0.6, 0.05), VAL_SEED0, 3, {})
    for k in ("error", "error_true"):  # from the infos, float64: bit for bit
        np.testing.assert_array_equal(a[k], b[k])
    # SB3's VecEnv hands rewards over as float32 (its buffers' type): 200 roundings
    np.testing.assert_allclose(a["return"], b["return"], rtol=1e-7)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tracking") / "run"
    argv = ["--out", str(out), "--timesteps", "2048", "--n-envs", "16"]
    argv += ["--eval-freq", "1024", "--eval-episodes", "2", "--no-progress"]
    assert trainer.main(argv) == 0
    return out


def test_trainer_writes_a_run_folder_that_loads_for_tracking_only(tiny_run):
    for name in ("args.yml", "config.yml", "model.zip", "vecnormalize.npz", "train_stats.json"):
        assert (tiny_run / name).is_file(), name
    assert (tiny_run / "best" / "best_model.zip").is_file()
    assert TRACKING_ID in (tiny_run / "config.yml").read_text()
    pol = LearnedPolicy.load(tiny_run / "model.zip", "ppo", env_id=TRACKING_ID)
    assert pol.frame_stack == 4
    rec = run_policy(pol, VAL_SEED0, 2, {})
    assert np.all(np.isfinite(rec["return"]))
    assert np.all(rec["return"] < 0)
    with pytest.raises(RunError, match="ServoTracking-v0, not servo_env/ServoTuning-v1"):
        LearnedPolicy.load(tiny_run / "model.zip", "ppo", env_id=ENV_ID)


def test_trainer_refuses_a_folder_with_a_model_and_bad_counts(tiny_run, capsys):
    for argv in (
        ["--out", str(tiny_run)],
        ["--out", str(tiny_run.parent / "x"), "--eval-episodes", "0"],
        ["--out", str(tiny_run.parent / "x"), "--timesteps", "0"],
    ):
        with pytest.raises(SystemExit) as e:
            trainer.main(argv)
        assert e.value.code == 2
    assert not (tiny_run.parent / "x").exists()


def test_benchmark_pools_learned_seeds(tiny_run, tmp_path):
    model = tiny_run / "model.zip"
    spec = f"ppo.s1={model},ppo.s2={model}"
    assert tracking.main(["--out", str(tmp_path), "--episodes", "2", "--learned", spec]) == 0
    rows = [r for r in csv.DictReader((tmp_path / "episodes.csv").open()) if r["tuner"] == "ppo"]
    assert sorted((r["run"], r["episode"]) for r in rows) == [
        ("0", "0"),
        ("0", "1"),
        ("1", "0"),
        ("1", "1"),
    ]
    assert "| ppo | 2 |" in (tmp_path / "results.md").read_text()


def test_a_fine_tuning_starts_at_the_policy_and_its_statistics(tiny_run, tmp_path):
    from agents.runs.statistics import read_stats

    out = tmp_path / "fine"
    argv = ["--out", str(out), "--timesteps", "2048", "--n-envs", "16", "--eval-freq", "0"]
    assert trainer.main([*argv, "--init-policy", str(tiny_run / "model.zip"), "--no-progress"]) == 0
    stats = json.loads((out / "train_stats.json").read_text())
    assert Path(stats["initialised_from"]).resolve() == (tiny_run / "model.zip").resolve()
    # the normalisation carried on from the source's statistics, not from zero
    before = read_stats(tiny_run / "vecnormalize.npz").obs_count
    after = read_stats(out / "vecnormalize.npz").obs_count
    assert after == pytest.approx(before + 2048, abs=64)  # 16 a reset


def test_a_fine_tuning_refuses_a_servo_tuning_model(tmp_path):
    argv = ["--out", str(tmp_path / "x"), "--timesteps", "2048", "--no-progress"]
    with pytest.raises(SystemExit) as e:
        trainer.main([*argv, "--init-policy", "agents/data/residual_mpc/s1/model.zip"])
    assert e.value.code == 2
    assert not (tmp_path / "x").exists()
