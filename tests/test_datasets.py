"""Minari datasets of the tuners (``python -m agents.datasets``) and the offline tuners.

A small build (12 episodes in batches of 8, so two batches) of three datasets is shared
by the module; each test checks one promise of issue 20: spaces, metadata and episode
count against the env, ``recover_environment``, exact replays from the stored seeds,
the true condition in the infos, and offline tuners that train from a dataset alone.
"""

from __future__ import annotations

import json
import os

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.benchmark import evaluate
from agents.datasets import build
from agents.learning import offline
from servo_env import ENV_ID, __version__

minari = pytest.importorskip("minari")

EPISODES = 12
ORACLE = "servo_env/ServoTuning/oracle-v0"
RANDOM = "servo_env/ServoTuning/random-v0"
RIG = "servo_env/ServoTuning/realistic/oracle-v0"


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    out = tmp_path_factory.mktemp("minari")
    before = os.environ.get("MINARI_DATASETS_PATH")
    argv = ["--out", str(out), "--episodes", str(EPISODES), "--batch", "8", "--no-progress"]
    assert build.main([*argv, "--only", "oracle,random,realistic/oracle"]) == 0
    yield out
    if before is None:
        os.environ.pop("MINARI_DATASETS_PATH", None)
    else:
        os.environ["MINARI_DATASETS_PATH"] = before


def _load(root, dataset_id):
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    return minari.load_dataset(dataset_id)


@pytest.mark.parametrize("dataset_id", [ORACLE, RANDOM, RIG])
def test_spaces_metadata_and_counts_match_the_env(root, dataset_id):
    ds = _load(root, dataset_id)
    spec = build.SPECS[dataset_id]
    env = gym.make(ENV_ID, **spec.env_kwargs)
    assert ds.observation_space == env.observation_space
    assert ds.action_space == env.action_space
    assert ds.total_episodes == EPISODES
    assert ds.total_steps == EPISODES * 200
    assert ds.spec.env_spec.id == ENV_ID
    assert json.loads(json.dumps(ds.spec.env_spec.kwargs)) == json.loads(
        json.dumps(spec.env_kwargs)
    )
    meta = ds.storage.metadata
    assert meta["algorithm_name"] == spec.policy.split("=")[0]
    assert __version__ in meta["code_permalink"]
    assert f"{EPISODES} episodes" in meta["description"]
    assert json.dumps(spec.env_kwargs) in meta["description"]
    summary = json.loads((root / "datasets.json").read_text())[dataset_id]
    assert summary["episodes"] == EPISODES
    assert summary["steps"] == ds.total_steps


@pytest.mark.parametrize("dataset_id", [ORACLE, RIG])
def test_an_episode_replays_exactly_in_the_recovered_env(root, dataset_id):
    """Episode 9 (second batch): its seed and actions in ``recover_environment()`` give
    its observations, rewards and infos' true condition bit for bit."""
    ds = _load(root, dataset_id)
    ep = ds[9]
    env = ds.recover_environment()
    assert env.spec.kwargs == ds.spec.env_spec.kwargs
    obs, info = env.reset(seed=build.SEED + 9)
    np.testing.assert_array_equal(obs, ep.observations[0])
    rewards = []
    for k, a in enumerate(ep.actions):
        obs, r, terminated, truncated, info = env.step(a)
        np.testing.assert_array_equal(obs, ep.observations[k + 1])
        assert info["condition"]["t_l"] == ep.infos["condition_t_l"][k + 1]
        assert info["tuning"]["x0"] == ep.infos["tuning_x0"][k + 1]
        assert not terminated
        assert truncated == ep.truncations[k]
        rewards.append(r)
    np.testing.assert_array_equal(rewards, ep.rewards)


def test_datasets_of_one_setting_hold_the_same_episodes(root):
    """Same seeds, same scenarios: the true condition of the oracle's episode k is the
    random tuner's (the tuners differ, the plant's conditions do not)."""
    a, b = _load(root, ORACLE), _load(root, RANDOM)
    for k in (0, 11):
        for key in ("condition_v_off", "condition_t_l", "condition_temperature"):
            np.testing.assert_array_equal(a[k].infos[key], b[k].infos[key])
        assert not np.array_equal(a[k].actions, b[k].actions)


def test_the_oracle_dataset_is_in_the_zone_and_random_is_not(root):
    zone = {
        d: np.mean([np.mean(ep.infos["in_zone"][1:]) for ep in _load(root, d).iterate_episodes()])
        for d in (ORACLE, RANDOM)
    }
    assert zone[ORACLE] > 0.9
    assert zone[RANDOM] < 0.2


def test_the_command_refuses_unknown_names_and_existing_datasets(root, capsys):
    with pytest.raises(SystemExit) as e:
        build.main(["--out", str(root), "--only", "nope"])
    assert e.value.code == 2
    assert "unknown nope" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        build.main(["--out", str(root), "--only", "oracle"])
    assert e.value.code == 2
    assert "--overwrite" in capsys.readouterr().err


# --- offline tuners -------------------------------------------------------------------


@pytest.mark.parametrize("algo", ["bc", "iql"])
def test_an_offline_tuner_trains_from_the_dataset_and_runs_in_the_benchmark(root, tmp_path, algo):
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    data = offline.load_transitions(ORACLE)
    assert data.s.shape == (EPISODES * 200, offline.FRAMES * 66)
    logged = []
    saved = offline.train(data, algo, steps=300, batch=64, log=logged.append)
    first, last = (float(m.split("loss ")[1]) for m in (logged[0], logged[-1]))
    assert last < first  # the policy's loss falls
    path = tmp_path / f"{algo}.pt"
    torch.save({**saved, "dataset": ORACLE}, path)
    pol = offline.OfflinePolicy.load(path)
    act, _ = pol.predict(np.zeros((3, 66), np.float32), episode_start=np.ones(3, bool))
    assert act.shape == (3, 2)
    assert np.all(np.abs(act) <= 1)
    out = tmp_path / "rep"
    argv = ["--policies", f"{algo}=offline:{path}", "--scenarios", "val", "--horizon", "6"]
    assert evaluate.main([*argv, "--out", str(out)]) == 0
    assert f"{algo},all,1,16" in (out / "results.csv").read_text()
    assert f"offline {algo}" in (out / "results.md").read_text()


def test_frames_stack_as_sb3_does():
    obs = np.arange(6, dtype=np.float32).reshape(3, 2)
    st = offline.stack_frames(obs, 2)
    np.testing.assert_array_equal(st, [[0, 0, 0, 1], [0, 1, 2, 3], [2, 3, 4, 5]])
    # the policy's own stack gives the same rows step by step
    pol = offline.OfflinePolicy.__new__(offline.OfflinePolicy)
    pol.frames, pol._stack = 2, None
    pol.mean, pol.std = np.zeros(4, np.float32), np.ones(4, np.float32)
    rows = []
    pol.pi = lambda x: (rows.append(x.numpy().copy()), torch.zeros((1, 2)))[1]
    for k in range(3):
        pol.predict(obs[k : k + 1], episode_start=np.array([k == 0]))
    np.testing.assert_array_equal(np.concatenate(rows), st)


def test_an_offline_file_that_would_run_code_is_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"algo": "bc", "payload": gym.spaces.Box(0, 1)}, path)  # an object, pickled
    with pytest.raises(ValueError, match="not an offline tuner"):
        offline.OfflinePolicy.load(path)


# --- the shipped offline tuners' card --------------------------------------------------


def test_the_offline_card_is_current_and_its_snippet_runs():
    import csv
    import re

    from agents.cards import offline as card

    assert not card.stale(), "run: .venv/bin/python -m agents.cards"
    text = (card.FOLDER / "README.md").read_text()
    with open(card.SNAPSHOT / "results.csv", newline="") as f:
        rows = {(r["policy"], r["group"]): r for r in csv.DictReader(f)}
    for t in card.TUNERS:
        r = rows[(t, "all")]
        cell = f"{float(r['time_in_zone_pct']):.2f} ± {float(r['time_in_zone_pct_ci95']):.2f}"
        assert f"| {t} | all |" in text
        assert cell in text
    code = re.search(r"```python\n(.*?)```", text, re.S)[1].replace("range(200)", "range(5)")
    scope: dict = {}
    exec(code, scope)  # noqa: S102 (the card's own snippet, as a reader would run it)
    assert scope["action"].shape == (1, 2)
