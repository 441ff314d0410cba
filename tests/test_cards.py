"""The shipped policies' model cards (``python -m agents.cards``) and their rl-zoo3 export.

The committed cards are what the generator writes; their figures are the benchmark
snapshot's (parsed back from the card, the policy each folder belongs to taken from the
Makefile, not from the generator); the Python snippet of a card runs; the zoo export
loads with rl-zoo3's own loader and acts exactly as the original run folder does; and
``rl_zoo3.enjoy`` runs it.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import re
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.cards import __main__ as cli
from agents.cards.card import benchmarks
from agents.cards.plot import PNG, read_source_tag
from agents.cards.sources import CardError, read_run_folder, shipped_folders
from agents.cards.zoo import ZOO_ENV, zoo_export
from servo_env import ENV_ID, MAX_EPISODE_STEPS

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data"
FOLDERS = [
    *(f"ppo/s{k}" for k in range(1, 6)),
    *(f"policy/s{k}" for k in range(1, 6)),
    *(f"student_mpc/s{k}" for k in range(1, 6)),
    *(f"ppo_rig/s{k}" for k in range(1, 6)),
    *(f"residual_mpc/s{k}" for k in range(1, 6)),
    *(f"residual_mpc_valves/s{k}" for k in range(1, 6)),
]
PM = re.compile(r"^(-?[\d.]+) ± ([\d.]+)$")


def _makefile_labels() -> dict[str, str]:
    """``{folder below agents/data: benchmark label}`` of the Makefile's benchmark sets.

    A learned tuner's name stands for its registered seeds, ``NAME.sK``.
    """
    from agents.benchmark.policy_specs import expand

    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    out = {}
    for var in ("IDEAL", "REALISTIC_SET", "SPREAD_SET"):
        value = re.search(rf"^{var} := (.*)$", text, re.M)[1]
        for item in (e for name in value.split(",") for e in expand(name)):
            label, eq, spec = item.partition("=")
            kind, _, path = spec.partition(":")
            if eq and kind == "ppo":
                out[str(Path(path).parent.relative_to("agents/data").as_posix())] = label
    return out


LABELS = _makefile_labels()


def _expected(folder: str) -> tuple[str, str]:
    """(summary CSV, policy row) that holds ``folder``'s benchmark figures."""
    if folder.startswith(("ppo_rig/", "residual_mpc/")):
        # trained and benchmarked in the realistic setting (make run's second pass)
        return "realistic_results.csv", LABELS[folder].split(".s")[0]
    if folder.startswith("residual_mpc_valves/"):  # trained across the plant spread
        return "spread_results.csv", LABELS[folder].split(".s")[0]
    return "results.csv", LABELS[folder].split(".s")[0]


def _csv(name: str) -> list[dict]:
    with (DATA / name).open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _card(folder: str) -> str:
    return (ROOT / "agents" / "data" / folder / "README.md").read_text(encoding="utf-8")


def _front_matter(text: str) -> dict:
    assert text.startswith("---\n")
    return yaml.safe_load(text.split("---\n", 2)[1])


def _section(text: str, heading: str) -> str:
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def _rounds(card_value: str, mean: str, half: str):
    """The card's ``m +/- h`` (or ``m ± h``) against the CSV's, rounded to 2 places."""
    m, h = re.split(r" \+/- | ± ", card_value)
    assert m == f"{float(mean):.2f}", (card_value, mean)
    assert h == f"{float(half):.2f}", (card_value, half)


def test_every_shipped_folder_has_a_card():
    """The generator's folders are the Makefile's benchmarked models, each with a card."""
    data = ROOT / "agents" / "data"
    assert sorted(f.relative_to(data).as_posix() for f in shipped_folders()) == sorted(FOLDERS)
    assert set(LABELS) == set(FOLDERS)
    for folder in FOLDERS:
        assert (data / folder / "README.md").is_file()


def test_committed_cards_are_what_the_generator_writes(capsys):
    assert cli.main(["--check"]) == 0, capsys.readouterr().err


def test_check_finds_stale_cards_and_figures(tmp_path, monkeypatch, capsys):
    """``write`` then ``stale`` on a copy: nothing; an edited card, a figure of another
    history and a figure where there is no history are each reported, and rewritten."""
    benches = benchmarks()
    run = read_run_folder(ROOT / "agents" / "data" / "ppo" / "s2", benches)
    copy = dataclasses.replace(run, folder=tmp_path)
    for f in run.folder.iterdir():
        if f.name not in ("README.md", PNG):
            (tmp_path / f.name).write_bytes(f.read_bytes())
    assert cli.stale(copy) == [f"{copy.rel}/README.md", f"{copy.rel}/{PNG}"]
    assert sorted(p.name for p in cli.write(copy)) == ["README.md", PNG]
    assert cli.stale(copy) == []
    assert cli.write(copy) == []  # nothing to do
    card = tmp_path / "README.md"
    card.write_text(card.read_text(encoding="utf-8").replace("± ", "+- ", 1), encoding="utf-8")
    assert cli.stale(copy) == [f"{copy.rel}/README.md"]
    monkeypatch.setattr(cli, "runs", lambda: [copy])
    assert cli.main(["--check"]) == 1
    assert "out of date" in capsys.readouterr().err
    other = dataclasses.replace(copy, history_sha256="0" * 64)
    assert f"{copy.rel}/{PNG}" in cli.stale(other)
    no_history = dataclasses.replace(copy, history=None, history_sha256=None)
    assert any("no validation history" in x for x in cli.stale(no_history))
    cli.write(no_history)
    assert not (tmp_path / PNG).exists()


@pytest.mark.parametrize("folder", FOLDERS)
def test_card_figures_are_the_snapshots(folder):
    """Front matter and benchmark table, parsed back, equal the summary CSV's rows."""
    text = _card(folder)
    csv_name, policy = _expected(folder)
    rows = {r["group"]: r for r in _csv(csv_name) if r["policy"] == policy}
    front = _front_matter(text)
    assert front["library_name"] == "stable-baselines3"
    assert {ENV_ID, "reinforcement-learning", "stable-baselines3"} <= set(front["tags"])
    (model,) = front["model-index"]
    assert model["name"] == "PPO"
    (result,) = model["results"]
    assert result["task"]["type"] == "reinforcement-learning"
    assert result["dataset"]["name"] == ENV_ID
    config = csv_name.split("_")[0] if "_" in csv_name else "default"
    assert result["dataset"]["config"] == config
    metrics = {m["type"]: m["value"] for m in result["metrics"]}
    pairs = [("mean_reward", "episode_reward"), ("time_in_zone_pct", "time_in_zone_pct")]
    for card_key, col in pairs:
        _rounds(metrics[card_key], rows["all"][col], rows["all"][col + "_ci95"])
    table = [
        [c.strip() for c in line.strip().strip("|").split("|")]
        for line in _section(text, "Benchmark").splitlines()
        if line.startswith("|")
    ]
    head = table[0]
    assert head[:4] == ["policy", "group", "runs", "episodes"]
    mine = [r for r in table[2:] if r[0] == f"`{policy}`"]
    assert [r[1] for r in mine] == ["nominal", "drift", "all"]
    metric_cols = [k for k in _csv(csv_name)[0] if k + "_ci95" in _csv(csv_name)[0]]
    assert len(head) == 4 + len(metric_cols)
    for r in mine:
        row = rows[r[1]]
        assert r[2:4] == [row["runs"], row["episodes"]]
        for cell, col in zip(r[4:], metric_cols, strict=True):
            assert PM.match(cell), cell
            _rounds(cell, row[col], row[col + "_ci95"])
    if policy in ("ppo", "policy", "student-mpc"):
        assert f"These figures pool the {rows['all']['runs']} seeds of `{policy}`" in text


@pytest.mark.parametrize("folder", FOLDERS)
def test_card_facts_are_the_folders(folder):
    """Seed, steps, wall time and the x0 figure come from the folder and the snapshot."""
    import json

    from agents.runs.zoo_yaml import read_yaml

    run = ROOT / "agents" / "data" / folder
    text = _card(folder)
    args = read_yaml(run / "args.yml")
    stats = json.loads((run / "train_stats.json").read_text())
    model = _section(text, "Model")
    assert f"| seed | {args['seed']} |" in model
    assert f"{stats['seconds'] / 60:.1f} min" in model
    if "timesteps" in stats:
        assert f"| env steps | {stats['timesteps']:,} |" in model
    else:
        assert f"| samples | {stats['rounds'][-1]['samples']:,} " in model
    label = LABELS[folder]
    csv_name, _ = _expected(folder)
    md = (DATA / csv_name.replace(".csv", ".md")).read_text()
    pct = re.search(rf"^{re.escape(label)}: x0 at its upper limit \(1.5\) on ([\d.]+) %", md, re.M)
    assert f"on {pct[1]} % of this model's steps" in text
    if (run / "evaluations.npz").is_file():
        assert f"![Validation returns]({PNG})" in text
        assert read_source_tag(run / PNG) is not None
    else:
        assert "kept no validation history" in text
        assert not (run / PNG).exists()
    assert "evaluate.py --policies " in text
    assert f"ppo:agents/data/{folder}/model.zip" in text
    # a residual base that identifies as an older one says so, option by option
    resid = str(read_yaml(run / "config.yml").get(ENV_ID, {}).get("residual") or "")
    if "base='zone-mpc'" in resid:
        for flag, older in (
            ("input_fit=True", "reads the input from the window's envelope"),
            ("load_ramp=True", "holds the load constant over the window"),
        ):
            assert (older in text) is (flag not in resid), (folder, flag)


def test_card_is_a_hugging_face_model_card():
    """huggingface_hub parses the front matter's model-index as huggingface_sb3 writes it."""
    from huggingface_hub import ModelCard
    from huggingface_sb3.push_to_hub import _generate_metadata

    path = ROOT / "agents" / "data" / "ppo/s1" / "README.md"
    card = ModelCard.load(path)
    theirs = _generate_metadata("PPO", ENV_ID, 0.0, 0.0).to_dict()
    assert card.data.library_name == theirs["library_name"]
    assert card.data.tags == theirs["tags"]
    ours = _front_matter(path.read_text(encoding="utf-8"))
    t_res, o_res = theirs["model-index"][0]["results"][0], ours["model-index"][0]["results"][0]
    assert t_res["task"] == o_res["task"]
    assert set(t_res["dataset"]) <= set(o_res["dataset"])
    assert set(t_res["metrics"][0]) == set(o_res["metrics"][0])
    rows = {r["group"]: r for r in _csv("results.csv") if r["policy"] == "ppo"}
    (reward,) = [r for r in card.data.eval_results if r.metric_type == "mean_reward"]
    _rounds(reward.metric_value, rows["all"]["episode_reward"], rows["all"]["episode_reward_ci95"])
    assert reward.dataset_name == ENV_ID
    assert reward.dataset_split == "test"


@pytest.mark.parametrize("folder", ["ppo/s1", "ppo_rig/s1", "student_mpc/s1"])
def test_card_snippet_runs(folder, monkeypatch, capsys):
    """The card's Python block, executed as it stands, with the env's episodes cut to 5
    steps: it loads this folder's model in its env options and runs one episode."""
    import servo_env.envs.sb3 as sb3

    snippet = re.findall(r"```python\n(.*?)```", _card(folder), re.S)
    assert len(snippet) == 1
    made = []

    class Short(sb3.ServoTuningVecEnv):
        def __init__(self, num_envs=8, max_episode_steps=None, **kw):
            super().__init__(num_envs=num_envs, max_episode_steps=5, **kw)
            made.append(kw)

    monkeypatch.setattr(sb3, "ServoTuningVecEnv", Short)
    monkeypatch.chdir(ROOT)
    exec(compile(snippet[0], f"{folder}/README.md", "exec"), {})  # noqa: S102
    out = capsys.readouterr().out
    m = re.fullmatch(r"(\d+) steps: reward (-?[\d.]+), in zone (\d+) steps\n", out)
    assert m, out
    assert int(m[1]) == 5
    assert 0 <= int(m[3]) <= 5
    from agents.runs.hyperparams import read_hyperparams

    env_kwargs = read_hyperparams(ROOT / "agents" / "data" / folder / "config.yml").get(
        "env_kwargs"
    )
    # the snippet's env (and the loader's one-env probe of the spaces), in the run's options
    assert made
    assert all(kw == (env_kwargs or {}) for kw in made)


def _zoo_env_and_model(out: Path, seed: int):
    """The env and model as rl_zoo3.enjoy builds and loads them (its own functions)."""
    from huggingface_sb3 import EnvironmentName
    from rl_zoo3 import ALGOS
    from rl_zoo3.utils import create_test_env, get_model_path, get_saved_hyperparams

    name = EnvironmentName(ENV_ID)
    _, model_path, log_path = get_model_path(1, str(out), "ppo", name)
    hp, stats = get_saved_hyperparams(os.path.join(log_path, name), test_mode=True)
    env_kwargs = hp.pop("env_kwargs", {})
    saved = dict(hp)  # create_test_env deletes the wrapper keys it applies
    with open(os.path.join(log_path, name, "args.yml")) as f:
        args = yaml.load(f, Loader=yaml.UnsafeLoader)  # noqa: S506 (what enjoy does)
    if args["env_kwargs"] is not None:
        env_kwargs = args["env_kwargs"]
    env = create_test_env(
        name.gym_id,
        n_envs=1,
        stats_path=stats,
        seed=seed,
        should_render=False,
        hyperparams=hp,
        env_kwargs=env_kwargs,
    )
    return env, ALGOS["ppo"].load(model_path, device="cpu"), saved


@pytest.mark.slow
# (a residual run is refused: rl-zoo3's env stack cannot hold its wrapper)
@pytest.mark.parametrize("folder", ["ppo/s1", "ppo_rig/s1", "ppo_rig/s2"])
def test_zoo_export_acts_as_the_run(folder, tmp_path):
    """The export's files, read by rl-zoo3's loader, give the same observations and
    actions as the run folder through ``LearnedPolicy``, across an episode's end."""
    from agents.learning.rl import LearnedPolicy
    from agents.runs.zoo_yaml import read_yaml
    from servo_env.envs.sb3 import ServoTuningVecEnv

    run = ROOT / "agents" / "data" / folder
    out = tmp_path / "zoo"
    written = zoo_export(run, out)
    log = out / "ppo" / f"{ZOO_ENV}_1"
    assert written["model"] == log / f"{ZOO_ENV}.zip"
    assert written["config"] == log / ZOO_ENV / "config.yml"
    with zipfile.ZipFile(run / "model.zip") as a, zipfile.ZipFile(written["model"]) as b:
        assert a.namelist() == b.namelist()
        for name in a.namelist():
            if name != "data":  # the weights and the rest, unchanged
                assert a.read(name) == b.read(name), name
    assert ("vecnormalize" in written) == (run / "vecnormalize.npz").is_file()
    assert isinstance(read_yaml(written["config"]), dict)  # the project reads zoo's tag too
    env, model, hp = _zoo_env_and_model(out, seed=3)
    policy = LearnedPolicy.load(run / "model.zip", "ppo")
    venv = ServoTuningVecEnv(num_envs=1, **policy.env_kwargs)
    venv.seed(3)
    ours = policy.wrap(venv)
    assert ("env_wrapper" in hp) == policy.checked.info.normalized
    oz, oo = env.reset(), ours.reset()
    for _ in range(MAX_EPISODE_STEPS + 5):
        np.testing.assert_array_equal(oz, oo)
        az, _ = model.predict(oz, deterministic=True)
        ao, _ = policy.predict(oo)
        np.testing.assert_array_equal(az, ao)
        oz, _, dz, _ = env.step(az)
        oo, _, do, _ = ours.step(ao)
        assert dz[0] == do[0]
    env.close()


def test_zoo_export_refuses(tmp_path, capsys):
    run = ROOT / "agents" / "data" / "ppo" / "s1"
    zoo_export(run, tmp_path / "zoo")
    with pytest.raises(CardError, match="exists already"):
        zoo_export(run, tmp_path / "zoo")
    with pytest.raises(CardError, match="run folder"):
        zoo_export(tmp_path, tmp_path / "other")
    with pytest.raises(SystemExit) as e:
        cli.main(["zoo-export", str(run), "--out", str(tmp_path / "zoo")])
    assert e.value.code == 2
    assert "exists already" in capsys.readouterr().err
    assert cli.main(["zoo-export", str(run), "--out", str(tmp_path / "z2"), "--exp-id", "3"]) == 0
    assert (tmp_path / "z2" / "ppo" / f"{ZOO_ENV}_3" / f"{ZOO_ENV}.zip").is_file()


def _enjoy_commands(text: str) -> list[list[str]]:
    block = _section(text, "Usage").split("### With the RL Zoo", 1)[1]
    (bash,) = re.findall(r"```bash\n(.*?)```", block, re.S)
    return [line.split() for line in bash.replace(" \\\n", " ").splitlines()]


@pytest.mark.slow
def test_enjoy_runs_the_export(tmp_path, monkeypatch, capsys):
    """The card's two commands (export, then rl_zoo3.enjoy) into a temporary folder: enjoy
    plays two episodes and prints the mean reward the run folder gives on the same seed.

    Each runs as ``python -m`` would run it, in this process (``agents.cards``' ``main``
    with the command's arguments, and ``rl_zoo3.enjoy``'s ``enjoy`` with them as
    ``sys.argv``): a process of its own would import torch and the env once more.
    """
    from rl_zoo3.enjoy import enjoy as zoo_enjoy

    from agents.learning.rl import LearnedPolicy
    from servo_env.envs.sb3 import ServoTuningVecEnv

    export, enjoy = _enjoy_commands(_card("ppo/s1"))
    assert export[1:4] == ["-m", "agents.cards", "zoo-export"]
    assert export[-2] == "--out"
    assert enjoy[1:3] == ["-m", "rl_zoo3.enjoy"]
    out = str(tmp_path / "zoo")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.chdir(ROOT)  # the card's paths are the repository's
    assert cli.main([*export[3:-1], out]) == 0
    enjoy[enjoy.index("-f") + 1] = out
    monkeypatch.setattr(sys, "argv", ["rl_zoo3.enjoy", *enjoy[3:]])
    capsys.readouterr()
    zoo_enjoy()
    stdout = capsys.readouterr().out
    n = int(enjoy[enjoy.index("-n") + 1])
    episodes = n // MAX_EPISODE_STEPS
    assert f"{episodes} Episodes" in stdout
    assert f"Mean episode length: {MAX_EPISODE_STEPS:.2f} +/- 0.00" in stdout
    printed = float(re.search(r"Mean reward: (-?[\d.]+) \+/- ", stdout)[1])
    # the same episodes through the project's own stack (enjoy's default --seed 0)
    policy = LearnedPolicy.load(ROOT / "agents" / "data" / "ppo/s1" / "model.zip", "ppo")
    venv = ServoTuningVecEnv(num_envs=1)
    venv.seed(0)
    venv = policy.wrap(venv)
    obs, returns, total = venv.reset(), [], 0.0
    while len(returns) < episodes:
        obs, reward, done, _ = venv.step(policy.predict(obs)[0])
        total += float(reward[0])
        if done[0]:
            returns.append(total)
            total = 0.0
    assert printed == pytest.approx(np.mean(returns), abs=0.011)
