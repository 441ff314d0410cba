"""Run folders are data: reading one runs none of its text, and a kill never pairs files.

Each test is one case of issue 21, items 1-3: a ``config.yml`` that would run code, a
YAML alias bomb, a best-model set overwritten by a writer that was killed, and a resume
that must keep the run's best and its validation history.
"""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from run_helpers import EXTRACTOR, TINY_PPO

from agents.learning import step_dagger, train
from agents.runs import __main__ as runs_cli
from agents.runs import history, hyperparams, model_set, zoo_yaml
from agents.runs.errors import RunError
from agents.runs.expressions import parse_expression
from agents.runs.manifest import write_manifest
from agents.runs.statistics import read_stats

REPO = Path(__file__).resolve().parent.parent
SHIPPED = REPO / "agents" / "data" / "ppo/s1"
ENV = "servo_env/ServoTuning-v1"
# the tool tests' tiny PPO run, half as long: two validations at 512 and 1024 steps
TINY = {ENV: {**TINY_PPO[ENV], "n_timesteps": 1024}}


def _shipped_copy(dst: Path) -> Path:
    """The shipped PPO run folder's own files, copied (no other run's files)."""
    dst.mkdir(parents=True)
    for name in ("config.yml", "args.yml", "model.zip", "vecnormalize.npz"):
        shutil.copy(SHIPPED / name, dst / name)
    return dst


def _evil(run: Path, key: str, value: str) -> Path:
    cfg = run / "config.yml"
    doc = yaml.safe_load(cfg.read_text())
    doc[ENV][key] = value
    cfg.write_text(yaml.safe_dump(doc))
    return run


# --- 1. no text of a run folder runs ------------------------------------------------


@pytest.mark.parametrize("key", ["policy_kwargs", "normalize"])
def test_a_config_that_would_run_a_command_is_refused_by_every_reader(tmp_path, key, capsys):
    """The command would create a file; every reader refuses, naming the key, and it never
    appears: ``newest`` (read-only), ``check_set`` (evaluate's path) and ``--resume``."""
    marker = tmp_path / "pwned"
    run = _evil(
        _shipped_copy(tmp_path / "run"),
        key,
        f"__import__('os').system('touch {marker}') or dict()",
    )
    with pytest.raises(SystemExit) as e:
        runs_cli.main(["newest", str(run)])
    assert e.value.code == 2
    assert key in capsys.readouterr().err
    with pytest.raises(RunError, match=key):
        model_set.check_set(model_set.model_set(run / "model.zip"))
    with pytest.raises(SystemExit) as e:
        train.main(["--resume", str(run), "--timesteps", "10000000", "--no-progress"])
    assert e.value.code == 2
    assert not marker.exists()


@pytest.mark.parametrize(
    "source",
    [
        "importlib.import_module('os').system",
        "dict(a=importlib.import_module('subprocess').Popen)",
        "dict(activation_fn=th.load)",
        "dict(activation_fn=nn.functional.relu)",
        "dict(a=nn.__class__.__subclasses__)",
        "dict(a=open('/etc/passwd'))",
        "dict(a=[c for c in ()])",
        "dict(a=lambda: 0)",
        "dict(**{'a': 1})",
        "dict(a=1 + 1)",
        "dict(a=x)",
        "getattr(nn, 'ReLU')",
    ],
)
def test_the_grammar_refuses_anything_but_literals_dicts_and_classes(source):
    with pytest.raises(RunError, match="policy_kwargs"):
        parse_expression(source, "policy_kwargs")


def test_rl_zoo3_strings_still_mean_what_they_meant():
    """rl-zoo3's own spellings and ours build the same objects ``eval`` built."""
    import torch
    from torch import nn

    from agents.learning.features import SignalStats

    got = parse_expression(
        "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, "
        "net_arch=dict(pi=[256, 256], vf=[256]), optimizer_class=th.optim.RMSprop, "
        "optimizer_kwargs=dict(alpha=0.99, eps=1e-5, weight_decay=0), "
        f"features_extractor_class={EXTRACTOR}, squash=(True, None), w={{'a': 1.5}})",
        "policy_kwargs",
    )
    assert got == {
        "log_std_init": -2,
        "ortho_init": False,
        "activation_fn": nn.ReLU,
        "net_arch": {"pi": [256, 256], "vf": [256]},
        "optimizer_class": torch.optim.RMSprop,
        "optimizer_kwargs": {"alpha": 0.99, "eps": 1e-5, "weight_decay": 0},
        "features_extractor_class": SignalStats,
        "squash": (True, None),
        "w": {"a": 1.5},
    }
    # normalize holds literals only
    assert parse_expression("dict(norm_obs=True, norm_reward=False)", "normalize", classes=False)
    with pytest.raises(RunError, match="no class"):
        parse_expression("dict(a=nn.ReLU)", "normalize", classes=False)


def test_every_shipped_config_resolves_through_the_grammar():
    files = sorted((REPO / "agents" / "hyperparams").glob("*.yml"))
    files += sorted((REPO / "agents" / "data").rglob("config.yml"))
    assert len(files) >= 15
    for f in files:
        doc = zoo_yaml.read_yaml(f)
        if all("policy" not in entry for entry in doc.values()):  # a step-student's recipe
            assert step_dagger.load_config(f)["frames"] >= 1, f
            continue
        for env_id in doc:  # every env's entry (ServoTuning, ServoTracking)
            res = hyperparams.resolve(hyperparams.read_hyperparams(f, env_id))
            assert isinstance(res.model_kwargs["policy_kwargs"], dict), (f, env_id)


ALIAS_BOMB = "".join(
    f"{a}: &{a} [{', '.join([f'*{p}'] * 9) if p else ', '.join(['lol'] * 9)}]\n"
    for p, a in zip([None, *"abcdefgh"], "abcdefghi", strict=True)
)


def test_a_yaml_alias_bomb_is_refused_before_it_expands(tmp_path, capsys):
    """600 bytes that expand to 9^9 strings: refused as a config, an env_kwargs, a run."""
    assert len(ALIAS_BOMB) < 600
    bomb = tmp_path / "bomb.yml"
    bomb.write_text(f"{ENV}:\n  n_envs: 1\n  env_kwargs:\n" + _indent(ALIAS_BOMB, 4))
    with pytest.raises(yaml.YAMLError, match="expands to more than"):
        zoo_yaml.read_yaml(bomb)
    with pytest.raises(RunError, match="expands to more than"):
        hyperparams.read_hyperparams(bomb)
    run = _shipped_copy(tmp_path / "run")
    shutil.copy(bomb, run / "config.yml")
    with pytest.raises(SystemExit) as e:
        runs_cli.main(["newest", str(run)])
    assert e.value.code == 2
    assert "expands to more than" in capsys.readouterr().err
    # a few aliases, as yaml.dump writes for a shared object, are fine
    ok = tmp_path / "ok.yml"
    ok.write_text("a: &x [1, 2]\nb: *x\nc: *x\n")
    assert zoo_yaml.read_yaml(ok) == {"a": [1, 2], "b": [1, 2], "c": [1, 2]}


def _indent(text: str, n: int) -> str:
    return "".join(" " * n + line + "\n" for line in text.splitlines())


def test_yaml_that_is_not_a_file_or_not_text_is_refused(tmp_path):
    with pytest.raises(OSError, match="not a regular file"):
        zoo_yaml.read_yaml(tmp_path)
    blob = tmp_path / "b.yml"
    blob.write_bytes(b"a: \xff\xfe\n")
    with pytest.raises(yaml.YAMLError, match="not UTF-8"):
        zoo_yaml.read_yaml(blob)
    big = tmp_path / "big.yml"
    big.write_text("a: " + "x" * (zoo_yaml.MAX_BYTES + 1))
    with pytest.raises(yaml.YAMLError, match="larger than"):
        zoo_yaml.read_yaml(big)


# --- 2. a set is whole or refused -----------------------------------------------------


class _KilledWriter:
    """A model whose ``save`` dies after its statistics were written (a SIGKILL between)."""

    def __init__(self, vn_path: Path, count: float):
        from types import SimpleNamespace

        from stable_baselines3.common.running_mean_std import RunningMeanStd

        st = read_stats(vn_path)
        obs, ret = RunningMeanStd(shape=st.obs_mean.shape), RunningMeanStd(shape=())
        obs.mean, obs.var, obs.count = st.obs_mean, st.obs_var, count
        fields = ("clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward")
        self.vn = SimpleNamespace(
            obs_rms=obs, ret_rms=ret, training=True, **{k: getattr(st, k) for k in fields}
        )

    def get_vec_normalize_env(self):
        return self.vn  # what NormStats.of reads of a VecNormalize

    def save(self, path):
        raise KeyboardInterrupt  # stands for the kill: the zip is never replaced


def _count(p: Path) -> float:
    return read_stats(p).obs_count


@pytest.mark.parametrize("where", ["best", "final"])
def test_a_set_overwritten_by_a_killed_writer_is_refused(tmp_path, where):
    """best/ (at each new best) and model.zip (an in-place resume's end) are overwritten.

    A kill after the new statistics and before the new zip leaves the old zip beside
    the new statistics: check_set must refuse the pair, and a resume of the run must
    fall back to a whole set instead of the mixed one.
    """
    run = _shipped_copy(tmp_path / "run")
    if where == "best":
        model_set.copy_set(
            model_set.model_set(run / "model.zip"), model_set.model_set(run / "best/best_model.zip")
        )
    ms = model_set.model_set(run / ("best/best_model.zip" if where == "best" else "model.zip"))
    old = model_set.check_set(ms)
    with pytest.raises(KeyboardInterrupt):
        model_set.save_model_set(_KilledWriter(ms.vecnormalize, 4004.0), ms, replay_buffer=False)
    assert _count(ms.vecnormalize) == 4004.0  # the new statistics are on disk ...
    assert model_set.zip_timesteps(ms.model) == old.timesteps  # ... beside the old zip
    with pytest.raises(RunError, match="being overwritten"):
        model_set.check_set(ms)
    if where == "best":
        # the run still resumes: from the final model, whole
        assert model_set.newest_complete(run, log=lambda m: None).ms.kind == "final"
    else:
        with pytest.raises(RunError, match="no complete model"):
            model_set.newest_complete(run, log=lambda m: None)


def test_a_set_written_whole_passes_and_a_tampered_one_does_not(tmp_path):
    run = _shipped_copy(tmp_path / "run")
    ms = model_set.model_set(run / "model.zip")
    assert not ms.manifest.exists()  # written before manifests: accepted as it is
    model_set.check_set(ms)
    write_manifest(ms.manifest, ms.files())
    doc = json.loads(ms.manifest.read_text())
    assert set(doc["files"]) == {"model", "vecnormalize"}
    model_set.check_set(ms)
    with open(ms.vecnormalize, "ab") as f:
        f.write(b"\0")
    with pytest.raises(RunError, match="does not match"):
        model_set.check_set(ms)
    ms.manifest.write_text("{")
    with pytest.raises(RunError, match="not a readable manifest"):
        model_set.check_set(ms)


# --- 3. a resume keeps the run's best and its history ---------------------------------


@pytest.fixture(scope="module")
def evaluated_run(tmp_path_factory):
    """A tiny PPO run with two validations (512, 1024 steps) and a best/."""
    tmp = tmp_path_factory.mktemp("hist")
    conf = tmp / "tiny.yml"
    conf.write_text(yaml.safe_dump(TINY))
    out = tmp / "run"
    argv = ["-conf", str(conf), "--out", str(out), "--eval-freq", "512"]
    assert train.main([*argv, "--checkpoint-freq", "-1", "--no-progress"]) == 0
    return out


def _history(run: Path) -> dict:
    with np.load(run / "evaluations.npz") as z:
        return {k: z[k] for k in z.files}


def _raise_the_bar(run: Path, bar: float) -> None:
    """Make the run's past validations (and so its best) return ``bar``."""
    h = _history(run)
    h["results"] = np.full_like(h["results"], bar)
    np.savez(run / "evaluations.npz", **h)


def test_an_in_place_resume_keeps_the_best_and_the_history(evaluated_run, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(evaluated_run, run)
    before = _history(run)
    assert before["timesteps"].tolist() == [512, 1024]
    _raise_the_bar(run, 1e6)  # no validation of the resumed run can beat it
    best = (run / "best" / "best_model.zip").read_bytes()
    capsys.readouterr()
    argv = ["--resume", str(run), "--timesteps", "2048", "--eval-freq", "512"]
    assert train.main([*argv, "--checkpoint-freq", "-1", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "eval at 1536 steps" in printed
    assert "(new best)" not in printed
    assert (run / "best" / "best_model.zip").read_bytes() == best
    after = _history(run)
    assert after["timesteps"].tolist() == [512, 1024, 1536, 2048]
    np.testing.assert_array_equal(after["results"][:2], np.full_like(before["results"], 1e6))
    for k in ("ep_lengths", "time_in_zone_pct"):
        np.testing.assert_array_equal(after[k][:2], before[k])


def test_a_resume_beats_the_old_best_only_by_being_better(evaluated_run, tmp_path, capsys):
    """With the bar low, the first validation of the resume is a new best and is saved."""
    run = tmp_path / "run"
    shutil.copytree(evaluated_run, run)
    _raise_the_bar(run, -1e6)
    capsys.readouterr()
    argv = ["--resume", str(run), "--timesteps", "1536", "--eval-freq", "512"]
    assert train.main([*argv, "--checkpoint-freq", "-1", "--no-progress"]) == 0
    assert "(new best)" in capsys.readouterr().out
    assert model_set.check_set(model_set.model_set(run / "best/best_model.zip")).timesteps == 1536


def test_a_resume_into_a_new_folder_carries_history_and_best(evaluated_run, tmp_path):
    out = tmp_path / "next"
    src_best = model_set.check_set(model_set.model_set(evaluated_run / "best/best_model.zip"))
    argv = ["--resume", str(evaluated_run), "--out", str(out), "--timesteps", "1536"]
    assert train.main([*argv, "--eval-freq", "-1", "--checkpoint-freq", "-1", "--no-progress"]) == 0
    assert _history(out)["timesteps"].tolist() == [512, 1024]
    got = model_set.check_set(model_set.model_set(out / "best/best_model.zip"))
    assert got.timesteps == src_best.timesteps
    assert (out / "best/best_model.zip").read_bytes() == src_best.ms.model.read_bytes()


def test_history_up_to_the_resumed_model(evaluated_run):
    h = history.read_history(evaluated_run, ["time_in_zone_pct", "new_metric"], upto=600)
    assert h["timesteps"] == [512]
    assert np.isnan(h["new_metric"]).all()
    assert history.best_mean_return(history.empty_history([])) == -np.inf


def test_a_model_naming_a_moved_module_loads_from_its_config(tmp_path, monkeypatch):
    """A zip pickled before 0.2 (``agents.features``) loads as any other, no migration.

    Its pickled ``policy_kwargs`` are never read: the loader takes them from config.yml.
    The old zip is made here: the shipped policy's kwargs pickled with its features
    extractor's class under the old module path, every other member as shipped.
    """
    import base64
    import io
    import sys
    import zipfile

    import cloudpickle

    from agents.learning import features
    from agents.learning.rl import LearnedPolicy

    run = _shipped_copy(tmp_path / "old")
    with zipfile.ZipFile(SHIPPED / "model.zip") as z:
        members = {n: z.read(n) for n in z.namelist()}
    doc = json.loads(members["data"])
    raw = base64.b64decode(doc["policy_kwargs"][":serialized:"])
    kwargs = pickle.Unpickler(io.BytesIO(raw)).load()  # the shipped file: our own pickle
    cls = kwargs["features_extractor_class"]
    monkeypatch.setitem(sys.modules, "agents.features", features)
    monkeypatch.setattr(cls, "__module__", "agents.features")
    old = base64.b64encode(cloudpickle.dumps(kwargs)).decode()
    monkeypatch.undo()
    assert b"agents.features" in base64.b64decode(old)
    doc["policy_kwargs"][":serialized:"] = old
    members["data"] = json.dumps(doc).encode()
    with zipfile.ZipFile(run / "model.zip", "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    assert "agents.features" not in sys.modules
    # --init-policy's read (the weights only) takes it too: it failed on agents.features
    from agents.runs.model_zip import policy_state

    assert policy_state(run / "model.zip").keys() == policy_state(SHIPPED / "model.zip").keys()
    mine, shipped = LearnedPolicy.load(run / "model.zip"), LearnedPolicy.load(SHIPPED / "model.zip")
    obs = np.random.default_rng(0).uniform(-1, 1, (4, *mine.model.observation_space.shape))
    np.testing.assert_array_equal(mine.predict(obs)[0], shipped.predict(obs)[0])
