"""A stranger's run folder runs none of its pickles: issue 32, item 1.

Each payload is a pickle whose ``__reduce__`` creates a marker file when it is unpickled
(checked first: the payload is live).  It is planted in every ``:serialized:`` entry of a
copied shipped ``model.zip``'s ``data``, in its ``policy.pth``, in a ``vecnormalize.pkl``,
and (as text) in a ``config.yml``; then every read path runs -- ``newest``, ``evaluate``'s
``LearnedPolicy.load``, ``--resume``'s loader, ``--init-policy``'s weights, the cards,
``zoo-export`` and ``migrate`` without ``--trust`` -- and the marker must not exist.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.cards.sources import CardError, read_run_folder
from agents.learning import train
from agents.learning.rl import LearnedPolicy, algo_class, make_vec_env
from agents.learning.start import load_policy_weights
from agents.runs import __main__ as runs_cli
from agents.runs import model_set, model_zip
from agents.runs.errors import RunError
from agents.runs.manifest import write_manifest
from agents.runs.statistics import read_stats

REPO = Path(__file__).resolve().parent.parent
SHIPPED = REPO / "agents" / "data" / "ppo_rig" / "s2"  # normalised, with a manifest
ENV = "servo_env/ServoTuning-v1"
MIGRATE = "python -m agents.runs migrate"


class _Payload:
    """Unpickling this runs ``touch MARKER`` (what a hostile pickle on a hub would do)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _payload(marker: Path) -> bytes:
    return pickle.dumps(_Payload(marker))


def test_the_payload_is_live(tmp_path):
    marker = tmp_path / "ran"
    pickle.loads(_payload(marker))  # the test's own payload, to show it runs
    assert marker.exists()


def _copy(dst: Path) -> Path:
    shutil.copytree(SHIPPED, dst, ignore=shutil.ignore_patterns("*.png", "README.md"))
    return dst


def _plant_in_zip(run: Path, marker: Path, member: str = "data") -> None:
    """Every ``:serialized:`` entry of ``data`` (or the member ``member``) becomes the payload."""
    path = run / "model.zip"
    with zipfile.ZipFile(path) as z:
        members = {i: z.read(i) for i in z.infolist()}
    for info in members:
        if info.filename == member == "data":
            doc = json.loads(members[info])
            evil = base64.b64encode(_payload(marker)).decode()
            for entry in doc.values():
                if isinstance(entry, dict) and ":serialized:" in entry:
                    entry[":serialized:"] = evil
            members[info] = json.dumps(doc).encode()
        elif info.filename == member:
            members[info] = _payload(marker)
    with zipfile.ZipFile(path, "w") as z:
        for info, body in members.items():
            z.writestr(info, body)
    (run / "model.manifest.json").unlink()  # the manifest is the stranger's too


@pytest.fixture
def zip_payload(tmp_path):
    marker = tmp_path / "ran"
    run = _copy(tmp_path / "run")
    _plant_in_zip(run, marker)
    return run, marker


def test_newest_and_evaluate_run_no_pickle_of_the_zip(zip_payload, capsys):
    run, marker = zip_payload
    assert runs_cli.main(["newest", str(run)]) == 0
    assert "model.zip (2203648 steps)" in capsys.readouterr().out
    mine, shipped = LearnedPolicy.load(run / "model.zip"), LearnedPolicy.load(SHIPPED / "model.zip")
    obs = np.random.default_rng(1).uniform(-3, 3, (5, *mine.model.observation_space.shape))
    np.testing.assert_array_equal(mine.predict(obs)[0], shipped.predict(obs)[0])
    assert not marker.exists()


def test_zoo_export_passes_on_no_pickle_of_the_zip(zip_payload, tmp_path):
    """The export's pickles (rl-zoo3 reads them) are its own, built from config.yml."""
    from agents.cards import __main__ as cards_cli

    run, marker = zip_payload
    assert cards_cli.main(["zoo-export", str(run), "--out", str(tmp_path / "zoo")]) == 0
    (exported,) = (tmp_path / "zoo").rglob("*.zip")
    with zipfile.ZipFile(exported) as z:
        doc = json.loads(z.read("data"))
    for entry in doc.values():
        if isinstance(entry, dict) and ":serialized:" in entry:
            assert str(marker).encode() not in base64.b64decode(entry[":serialized:"])
    assert not marker.exists()


def test_the_resume_loader_and_init_policy_run_no_pickle_of_the_zip(zip_payload):
    """What ``--resume`` calls (``model_zip.load_model`` with the run's env) and what
    ``--init-policy`` calls (``load_policy_weights``): the weights come through, the
    payload never runs."""
    run, marker = zip_payload
    checked = model_set.check_set(model_set.model_set(run / "model.zip"))
    res = checked.info.resolved
    venv = make_vec_env(
        2, 0, frame_stack=res.frame_stack, env_kwargs=res.env_kwargs,
        vecnormalize=checked.vecnormalize,
    )  # fmt: skip
    model = model_zip.load_model(
        checked, algo_class("ppo"), observation_space=None, action_space=None, env=venv
    )
    assert model.num_timesteps == checked.timesteps
    assert model.learning_rate(1.0) == pytest.approx(5e-4)  # config.yml's lin_5e-4
    fresh = algo_class("ppo")(res.policy, venv, device="cpu", **res.model_kwargs)
    load_policy_weights(fresh, run / "model.zip")
    for k, v in model.policy.state_dict().items():
        if k != "log_std":
            assert (fresh.policy.state_dict()[k] == v).all(), k
    assert not marker.exists()


def test_a_payload_in_the_weights_is_refused(tmp_path):
    """``policy.pth`` goes through ``torch.load(weights_only=True)``: refused, not run."""
    marker = tmp_path / "ran"
    run = _copy(tmp_path / "run")
    _plant_in_zip(run, marker, member="policy.pth")
    with pytest.raises(RunError, match="cannot load"):
        LearnedPolicy.load(run / "model.zip")
    with pytest.raises(RunError, match="cannot read the policy"):
        model_zip.policy_state(run / "model.zip")
    assert not marker.exists()


def test_a_zip_entry_config_yml_cannot_give_is_refused(tmp_path):
    run = _copy(tmp_path / "run")
    path = run / "model.zip"
    with zipfile.ZipFile(path) as z:
        members = {i: z.read(i) for i in z.infolist()}
    for info in members:
        if info.filename == "data":
            doc = json.loads(members[info])
            doc["surprise"] = {":serialized:": base64.b64encode(_payload(tmp_path / "m")).decode()}
            members[info] = json.dumps(doc).encode()
    with zipfile.ZipFile(path, "w") as z:
        for info, body in members.items():
            z.writestr(info, body)
    (run / "model.manifest.json").unlink()
    with pytest.raises(RunError, match=r"pickles 'surprise'.*refused rather than unpickled"):
        LearnedPolicy.load(path)
    assert not (tmp_path / "m").exists()


@pytest.fixture
def pickled_run(tmp_path):
    """A folder of SB3's old format whose ``vecnormalize.pkl`` is a payload."""
    marker = tmp_path / "ran"
    run = _copy(tmp_path / "run")
    (run / "vecnormalize.npz").unlink()
    (run / "vecnormalize.pkl").write_bytes(_payload(marker))
    (run / "model.manifest.json").unlink()
    return run, marker


def _exit(fn, argv) -> int:
    with pytest.raises(SystemExit) as e:
        fn(argv)
    return int(e.value.code)


def test_a_pickled_folder_is_refused_by_every_reader_naming_migrate(pickled_run, capsys, tmp_path):
    run, marker = pickled_run
    want, out = f"{MIGRATE} {run} --trust", tmp_path / "o"
    assert _exit(runs_cli.main, ["newest", str(run)]) == 2
    assert want in capsys.readouterr().err
    for argv in (
        ["--resume", str(run), "--timesteps", "9999999", "--no-progress"],
        ["--init-policy", str(run / "model.zip"), "--timesteps", "64", "--out", str(out)],
    ):
        assert _exit(train.main, argv) == 2
        assert want in capsys.readouterr().err
    with pytest.raises(RunError, match="--trust"):
        LearnedPolicy.load(run / "model.zip")
    with pytest.raises(CardError, match="--trust"):
        read_run_folder(run, [])
    from agents.cards import __main__ as cards_cli

    assert _exit(cards_cli.main, ["zoo-export", str(run), "--out", str(out)]) == 2
    assert want in capsys.readouterr().err
    assert _exit(runs_cli.main, ["migrate", str(run)]) == 2  # no consent: nothing read
    assert want in capsys.readouterr().err
    assert (run / "vecnormalize.pkl").is_file()
    assert not marker.exists()
    assert not (tmp_path / "o").exists()


def test_evaluate_refuses_a_pickled_folder_before_its_outputs(pickled_run, tmp_path, capsys):
    from agents.benchmark import evaluate

    run, marker = pickled_run
    out = tmp_path / "rep"
    out.mkdir()
    (out / "results.md").write_text("old")
    argv = ["--policies", f"x=ppo:{run / 'model.zip'}", "--horizon", "8", "--out", str(out)]
    assert _exit(evaluate.main, argv) == 2
    assert "--trust" in capsys.readouterr().err
    assert (out / "results.md").read_text() == "old"
    assert not marker.exists()


def test_a_config_payload_runs_under_no_reader(tmp_path, capsys):
    """The text surface: a ``policy_kwargs`` that would run a command (issue 21's case,
    here through the new loader too)."""
    marker = tmp_path / "ran"
    run = _copy(tmp_path / "run")
    cfg = run / "config.yml"
    doc = yaml.safe_load(cfg.read_text())
    doc[ENV]["policy_kwargs"] = f"__import__('os').system('touch {marker}') or dict()"
    cfg.write_text(yaml.safe_dump(doc))
    assert _exit(runs_cli.main, ["newest", str(run)]) == 2
    with pytest.raises(RunError, match="policy_kwargs"):
        LearnedPolicy.load(run / "model.zip")
    assert not marker.exists()


def test_migrate_trust_converts_a_genuine_pickle_to_the_same_numbers(tmp_path, capsys):
    """The consented path: SB3's own ``VecNormalize.save`` of the shipped statistics,
    converted by ``migrate --trust``, gives the shipped ``.npz``'s numbers back, and the
    folder's manifest is rewritten to match (the zip untouched)."""
    from servo_env.envs.sb3 import ServoTuningVecEnv

    run = _copy(tmp_path / "run")
    zip_bytes = (run / "model.zip").read_bytes()
    stats = read_stats(run / "vecnormalize.npz")
    from stable_baselines3.common.vec_env import VecFrameStack

    vn = stats.wrap(VecFrameStack(ServoTuningVecEnv(num_envs=1, sensors="rig"), 4))
    vn.save(str(run / "vecnormalize.pkl"))
    (run / "vecnormalize.npz").unlink()
    old = {"model": run / "model.zip", "vecnormalize": run / "vecnormalize.pkl"}
    write_manifest(run / "model.manifest.json", old)  # as a 0.2 run's manifest listed them
    with pytest.raises(model_set.PickledRunError):
        model_set.check_set(model_set.model_set(run / "model.zip"))
    assert runs_cli.main(["migrate", str(run), "--trust"]) == 0
    assert "converted to vecnormalize.npz" in capsys.readouterr().out
    assert not (run / "vecnormalize.pkl").exists()
    back = read_stats(run / "vecnormalize.npz")
    for field in dataclasses.fields(stats):
        np.testing.assert_array_equal(getattr(back, field.name), getattr(stats, field.name))
    model_set.check_set(model_set.model_set(run / "model.zip"))  # the new manifest holds
    assert (run / "model.zip").read_bytes() == zip_bytes


def test_a_payload_in_the_npz_is_refused_not_loaded(tmp_path):
    """The new format's own attack: an object array (a pickle) inside vecnormalize.npz."""
    marker = tmp_path / "ran"
    run = _copy(tmp_path / "run")
    (run / "model.manifest.json").unlink()
    good = dict(np.load(run / "vecnormalize.npz", allow_pickle=False))
    evil = np.empty(1, dtype=object)
    evil[0] = _Payload(marker)
    np.savez(run / "vecnormalize.npz", **{**good, "obs_mean": evil})
    with pytest.raises(RunError, match="not readable as VecNormalize statistics"):
        model_set.check_set(model_set.model_set(run / "model.zip"))
    np.savez(run / "vecnormalize.npz", **{**good, "obs_var": np.full_like(good["obs_var"], np.nan)})
    with pytest.raises(RunError, match="obs_var must be a vector of finite reals"):
        LearnedPolicy.load(run / "model.zip")
    assert not marker.exists()


def test_statistics_without_observation_normalisation_round_trip(tmp_path):
    """``norm_obs=False`` (rewards only): SB3 keeps no obs_rms; saved and rebuilt so."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.runs.statistics import NormStats
    from servo_env.envs.sb3 import ServoTuningVecEnv

    vn = VecNormalize(ServoTuningVecEnv(num_envs=1), norm_obs=False, gamma=0.5)
    vn.ret_rms.update(np.array([1.0, 3.0]))
    NormStats.of(vn).save(tmp_path / "s.npz")
    back = read_stats(tmp_path / "s.npz")
    assert (back.norm_obs, back.gamma, back.ret_var) == (False, 0.5, pytest.approx(vn.ret_rms.var))
    again = back.wrap(ServoTuningVecEnv(num_envs=1), training=False)
    obs = again.reset()
    np.testing.assert_array_equal(again.get_original_obs(), obs)  # observations left as they are
