"""servo-train / servo-evaluate as a researcher uses them (issue 11, and issue 12's checkpoints).

Two tiny runs are shared by the module (PPO with an env option, SAC with a replay buffer);
every training here is a few thousand steps on one torch thread.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from run_helpers import EXTRACTOR, TINY_PPO, TINY_SAC

from agents.benchmark import evaluate
from agents.learning import train
from agents.learning.rl import LearnedPolicy, ServoMonitor, make_vec_env
from agents.runs import __main__ as runs_cli
from agents.runs import hyperparams, migrate, model_set
from agents.runs.errors import RunError
from agents.runs.replay_buffer import read_buffer
from agents.runs.statistics import read_stats
from servo_env.envs.sb3 import ServoTuningVecEnv

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parent.parent
PY = sys.executable


def _conf(tmp, doc, name):
    p = tmp / name
    p.write_text(yaml.safe_dump(doc))
    return p


def _exit_code(fn, argv, capsys=None):
    with pytest.raises(SystemExit) as e:
        fn(argv)
    return e.value.code


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ppo")
    out = tmp / "run"
    assert (
        train.main(
            [
                "--algo",
                "ppo",
                "-conf",
                str(_conf(tmp, TINY_PPO, "ppo.yml")),
                "--out",
                str(out),
                "--eval-freq",
                "1024",
                "--checkpoint-freq",
                "512",
                "--env-kwargs",
                "sensors:'rig'",
                "--no-progress",
            ]
        )
        == 0
    )
    return out


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sac")
    out = tmp / "run"
    assert (
        train.main(
            [
                "--algo",
                "sac",
                "-conf",
                str(_conf(tmp, TINY_SAC, "sac.yml")),
                "--out",
                str(out),
                "--eval-freq",
                "512",
                "--checkpoint-freq",
                "512",
                "--no-progress",
            ]
        )
        == 0
    )
    return out


def _count(npz) -> float:
    return read_stats(npz).obs_count


def _steps(run) -> int:
    return int(__import__("json").loads((Path(run) / "train_stats.json").read_text())["timesteps"])


# --- the run folder ------------------------------------------------------------------


def test_run_folder_is_self_contained_and_its_config_loads_back(ppo_run, sac_run):
    for name in (
        "config.yml",
        "args.yml",
        "model.zip",
        "vecnormalize.npz",
        "evaluations.npz",
        "best/best_model.zip",
        "best/vecnormalize.npz",
        "checkpoints/ppo_1024_steps.zip",
        "checkpoints/ppo_vecnormalize_1024_steps.npz",
    ):
        assert (ppo_run / name).is_file(), name
    for name in (
        "replay_buffer.npz",
        "best/replay_buffer.npz",
        "checkpoints/sac_replay_buffer_512_steps.npz",
    ):
        assert (sac_run / name).is_file(), name
    assert not list(ppo_run.rglob("*.pkl"))  # no pickles
    assert not list(sac_run.rglob("*.pkl"))
    raw = hyperparams.read_hyperparams(ppo_run / "config.yml")
    # the strings as given, not <function ...> / <class ...>
    assert raw["learning_rate"] == "lin_5e-4"
    assert EXTRACTOR in raw["policy_kwargs"]
    assert raw["env_kwargs"] == {"sensors": "rig"}
    res = hyperparams.resolve(raw)
    assert res.model_kwargs["policy_kwargs"]["features_extractor_class"].__name__ == "SignalStats"
    assert res.model_kwargs["learning_rate"](0.25) == pytest.approx(1.25e-4)
    assert yaml.safe_load((ppo_run / "args.yml").read_text())["algo"] == "ppo"


def test_tensorboard_has_validation_and_domain_metrics(ppo_run, sac_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    for run, algo in ((ppo_run, "ppo"), (sac_run, "sac")):
        ea = EventAccumulator(str(next((run / "tb").glob(f"{algo}_*"))))
        ea.Reload()
        tags = set(ea.Tags()["scalars"])
        for k in (
            "time_in_zone_pct",
            "zone_margin_db",
            "gain_advantage_db",
            "peak_margin_db",
            "worst_peak_excess_db",
            "travel",
        ):
            assert f"rollout/{k}" in tags, (algo, k)
            assert f"eval/{k}" in tags, (algo, k)
        assert "eval/mean_reward" in tags
        tz = [e.value for e in ea.Scalars("eval/time_in_zone_pct")]
        assert len(tz) >= 2
        assert all(0 <= v <= 100 for v in tz)


def test_monitor_metrics_are_the_benchmarks(tmp_path):
    """ServoMonitor's per-episode metrics (TensorBoard's) equal rollout.episode_metrics."""
    from agents.benchmark.rollout import EVAL_SEED, episode_metrics, make_eval_env, run_policy
    from agents.common.scenario_sets import load

    scen, _ = load("val")
    scen = scen[:3]

    class Const:
        def predict(self, obs, **kw):
            return np.tile([0.3, -0.4], (len(obs), 1)).astype(np.float32), None

    rec = run_policy(Const(), make_eval_env(scen, 12), 12)
    ref = episode_metrics(rec)
    base = make_eval_env(scen, 12)
    mon = ServoMonitor(base)
    base.seed(EVAL_SEED)
    base.set_options([{"scenario": i} for i in range(3)])
    obs = mon.reset()
    for _ in range(12):
        obs, _, dones, infos = mon.step(Const().predict(obs)[0])
    assert dones.all()
    for k in ("time_in_zone_pct", "zone_margin_db", "worst_peak_excess_db", "travel"):
        np.testing.assert_allclose(
            [i["episode"][k] for i in infos], ref[k], rtol=1e-9, atol=1e-12, err_msg=k
        )


def test_learned_policy_runs_the_training_stack(ppo_run):
    """LearnedPolicy.wrap on a raw env gives the observations (and so the actions) the
    training stack gives: the saved statistics + VecFrameStack in the run's order."""
    pol = LearnedPolicy.load(ppo_run / "model.zip")
    assert pol.algo == "ppo"
    assert pol.frame_stack == 4
    assert pol.env_kwargs == {"sensors": "rig"}
    train_stack = make_vec_env(
        3,
        11,
        frame_stack=4,
        training=False,
        vecnormalize=ppo_run / "vecnormalize.npz",
        env_kwargs={"sensors": "rig"},
    )
    raw = ServoTuningVecEnv(num_envs=3, sensors="rig")
    raw.seed(11)
    wrapped = pol.wrap(raw)
    a, b = train_stack.reset(), wrapped.reset()
    rng = np.random.default_rng(0)
    for k in range(6):
        np.testing.assert_allclose(a, b, atol=1e-6, err_msg=f"step {k}")
        np.testing.assert_allclose(
            pol.predict(a)[0], pol.model.predict(b, deterministic=True)[0], atol=1e-6
        )
        act = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        a, _, _, _ = train_stack.step(act)
        b, _, _, _ = wrapped.step(act)


# --- resume ----------------------------------------------------------------------------


def test_resume_from_checkpoint_and_best_restores_their_statistics(ppo_run, tmp_path):
    """Each resume continues that model's own VecNormalize (obs_rms.count), and --timesteps
    is the run's total.  Both resumed runs are then evaluated under their own labels, in
    their own env options (inherited from the run: sensors 'rig')."""
    outs = {}
    for label, src in (
        ("ckpt", ppo_run / "checkpoints" / "ppo_1024_steps.zip"),
        ("best", ppo_run / "best" / "best_model.zip"),
        ("final", ppo_run / "model.zip"),
    ):
        ms = model_set.model_set(src)
        before, done = _count(ms.vecnormalize), model_set.zip_timesteps(src)
        out = tmp_path / label
        assert (
            train.main(
                [
                    "--resume",
                    str(src),
                    "--out",
                    str(out),
                    "--timesteps",
                    "2560",
                    "--eval-freq",
                    "-1",
                    "--checkpoint-freq",
                    "-1",
                    "--no-progress",
                ]
            )
            == 0
        )
        assert _steps(out) == 2560
        # one reset (n_envs observations) plus every step since the model's own count
        assert _count(out / "vecnormalize.npz") == pytest.approx(before + 2560 - done + 4)
        outs[label] = out
    rep = tmp_path / "rep"
    assert (
        evaluate.main(
            [
                "--policies",
                f"ckpt={outs['ckpt']}/model.zip,best=ppo:{outs['best']}/model.zip,fixed",
                "--scenarios",
                "val",
                "--horizon",
                "8",
                "--out",
                str(rep),
                "--env-kwargs",
                "relief_sag:0.03",
            ]
        )
        == 0
    )
    import csv

    with open(rep / "results.csv") as f:
        rows = {(r["policy"], r["group"]) for r in csv.DictReader(f)}
    assert {("ckpt", "all"), ("best", "all"), ("fixed", "all")} <= rows
    md = (rep / "results.md").read_text()
    # each run in its own options, with --env-kwargs over them; the baseline in --env-kwargs
    assert "ckpt: ppo" in md
    assert '{"relief_sag": 0.03, "sensors": "rig"}' in md
    assert 'env options of every policy: {"relief_sag": 0.03}' in md


def test_resume_refuses_missing_statistics_and_mismatched_flags(ppo_run, tmp_path, capsys):
    run = tmp_path / "copy"
    shutil.copytree(ppo_run, run)
    (run / "best" / "vecnormalize.npz").unlink()
    out = tmp_path / "never"
    cases = [
        ["--resume", str(run / "best" / "best_model.zip"), "--out", str(out)],
        ["--resume", str(run / "model.zip"), "--out", str(out), "--algo", "sac"],
        ["--resume", str(run / "model.zip"), "--out", str(out), "--n-envs", "2"],
        ["--resume", str(run / "model.zip"), "--out", str(out), "-conf", "x.yml"],
        ["--resume", str(run / "model.zip"), "--out", str(out)],  # already at its total
        ["--resume", str(run / "model.zip"), "--out", str(ppo_run), "--timesteps", "4096"],
        ["--resume", str(run / "checkpoints" / "ppo_1024_steps.zip"), "--timesteps", "4096"],
    ]
    msgs = []
    for argv in cases:
        assert _exit_code(train.main, argv) == 2, argv
        msgs.append(capsys.readouterr().err)
        assert not out.exists()
    assert "statistics" in msgs[0]
    assert "missing" in msgs[0]
    assert "trained with ppo" in msgs[1]
    assert "already has 2048 steps" in msgs[4]
    assert "already holds" in msgs[5]
    assert "older than the run's newest model (2048 steps)" in msgs[6]


def test_sac_resume_restores_its_replay_buffer(sac_run, tmp_path):
    """SB3 calls callbacks before it stores the step's transition, so a checkpoint at 512
    steps holds 512 - n_envs transitions (SB3's own CheckpointCallback does the same); the
    resumed run keeps them, bit for bit, and adds its own."""
    src = sac_run / "checkpoints" / "sac_512_steps.zip"
    ms = model_set.model_set(src)
    rb = read_buffer(ms.replay_buffer)
    n = int(rb["pos"])  # the buffer is not full: its size is its next position
    assert not rb["full"]
    assert n * rb["observations"].shape[1] == 512 - 2
    out = tmp_path / "sac"
    assert (
        train.main(
            [
                "--resume",
                str(src),
                "--out",
                str(out),
                "--timesteps",
                "768",
                "--eval-freq",
                "-1",
                "--checkpoint-freq",
                "-1",
                "--no-progress",
            ]
        )
        == 0
    )
    after = read_buffer(out / "replay_buffer.npz")
    assert int(after["pos"]) * after["observations"].shape[1] == 512 - 2 + 256
    np.testing.assert_array_equal(after["observations"][:n], rb["observations"][:n])


# --- flags ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--timesteps", "0"], "integer in [1,"),
        (["--timesteps", "1.5"], "integer in [1,"),
        (["--n-envs", "0"], "integer in [1,"),
        (["--checkpoint-freq", "0"], "-1 to disable"),
        (["--checkpoint-freq", "-5"], "-1 to disable"),
        (["--eval-freq", "0"], "-1 to disable"),
        (["--seed", "-1"], "integer in [0,"),
        (["--resume", "/nonexistent/model.zip"], "does not exist"),
        (["-conf", "/nonexistent.yml"], "does not exist"),
        (["-params", "bogus"], "KEY:VALUE"),
        (["-params", "learning_rate:exp_1e-3"], "schedule"),
        (["-params", "n_steps:0"], "cannot build"),
        (["-params", "env_wrapper:'gymnasium.wrappers.ClipAction'"], "does not apply"),
        (["--env-kwargs", "no_such_option:1"], "cannot build"),
    ],
)
def test_train_refuses_bad_arguments_before_writing(tmp_path, capsys, argv, needle):
    out = tmp_path / "out"
    assert _exit_code(train.main, ["--out", str(out), "--timesteps", "64", *argv]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


def test_train_refuses_an_unwritable_out(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert _exit_code(train.main, ["--out", str(tmp_path / "file" / "run")]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_default_frequencies_give_a_short_run_validation_and_checkpoints():
    args = train.build_parser().parse_args([])
    assert train._eval_freq(args, 20_000) == 2_000
    assert train._checkpoint_freq(args, 20_000) == 4_000
    assert train._eval_freq(args, 2_200_000) == 50_000
    assert train._checkpoint_freq(args, 2_200_000) == 200_000
    assert "counted from its start" in train.build_parser().format_help()


def test_minus_one_disables_checkpoints_and_validation(tmp_path, capsys):
    before = signal.getsignal(signal.SIGINT)
    out = tmp_path / "r"
    assert (
        train.main(
            [
                "-conf",
                str(_conf(tmp_path, TINY_PPO, "p.yml")),
                "--out",
                str(out),
                "--timesteps",
                "256",
                "--eval-freq",
                "-1",
                "--checkpoint-freq",
                "-1",
                "--no-progress",
            ]
        )
        == 0
    )
    assert (out / "model.zip").is_file()
    assert not (out / "checkpoints").exists()
    assert not (out / "best").exists()
    assert "eval at" not in capsys.readouterr().out
    assert signal.getsignal(signal.SIGINT) is before  # train.main gave the handler back


def test_no_progress_prints_progress_and_each_validation(tmp_path, capsys):
    out = tmp_path / "r"
    assert (
        train.main(
            [
                "-conf",
                str(_conf(tmp_path, TINY_PPO, "p.yml")),
                "--out",
                str(out),
                "--timesteps",
                "512",
                "--eval-freq",
                "256",
                "--checkpoint-freq",
                "-1",
                "--no-progress",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "eval at 256 steps: mean return" in text
    assert "eval at 512 steps" in text
    assert "time in zone" in text
    assert "steps/s" in text
    ev = np.load(out / "evaluations.npz")
    assert list(ev["timesteps"]) == [256, 512]
    assert ev["time_in_zone_pct"].shape == (2, 16)


# --- corrupt checkpoints (issue 12) ------------------------------------------------------


def _truncate(p):
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _strip_policy(p):
    with zipfile.ZipFile(p) as z:
        members = {n: z.read(n) for n in z.namelist() if n != "policy.pth"}
    with zipfile.ZipFile(p, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)


CORRUPTIONS = {
    "truncated zip": lambda ms: _truncate(ms.model),
    "empty zip": lambda ms: ms.model.write_bytes(b""),
    "garbage zip": lambda ms: ms.model.write_bytes(os.urandom(4096)),
    "zip without policy": lambda ms: _strip_policy(ms.model),
    "missing statistics": lambda ms: ms.vecnormalize.unlink(),
    "truncated statistics": lambda ms: _truncate(ms.vecnormalize),
    "empty statistics": lambda ms: ms.vecnormalize.write_bytes(b""),
}


@pytest.mark.parametrize("what", list(CORRUPTIONS))
def test_corrupt_newest_checkpoint_is_skipped_and_refused(ppo_run, tmp_path, capsys, what):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copytree(ppo_run / "checkpoints", run / "checkpoints")
    for name in ("config.yml", "args.yml"):
        shutil.copy(ppo_run / name, run)
    # an atomic write cut short by SIGKILL leaves a hidden temporary file: never a candidate
    (run / "checkpoints" / ".ppo_4096_steps.zip.abc123.zip").write_bytes(b"PK\x03\x04")
    newest = model_set.model_set(run / "checkpoints" / "ppo_2048_steps.zip")
    CORRUPTIONS[what](newest)
    picked = model_set.newest_complete(run, log=lambda s: None)
    assert picked.ms.model.name == "ppo_1536_steps.zip"
    assert picked.timesteps == 1536
    assert (
        _exit_code(train.main, ["--resume", str(newest.model), "--out", str(tmp_path / "o")]) == 2
    )
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    assert "2048" in err, err
    assert not (tmp_path / "o").exists()


def test_no_complete_model_is_a_clear_refusal(tmp_path, capsys):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yml").write_text(yaml.safe_dump(TINY_PPO))
    (run / "checkpoints" / "ppo_512_steps.zip").write_bytes(b"")
    assert _exit_code(train.main, ["--resume", str(run)]) == 2
    assert "no complete model to resume" in capsys.readouterr().err


# --- evaluate at the door ----------------------------------------------------------------


@pytest.fixture
def door_cases(ppo_run, sac_run, tmp_path):
    return [
        (["--policies", "nope"], "unknown policy"),
        (["--policies", "ppo:/nonexistent/model.zip"], "no model at"),
        (["--policies", "fixed", "--episode", "999"], "--episode 999"),
        (
            ["--policies", f"ppo:{ppo_run}/model.zip,ppo:{ppo_run}/best/best_model.zip"],
            "given twice",
        ),
        (["--policies", f"ppo:{sac_run}/model.zip"], "trained with sac"),
        (["--policies", "fixed", "--env-kwargs", "no_such_option:1"], "env options"),
        (["--policies", "fixed", "--horizon", "0"], "integer in [1,"),
    ]


def test_evaluate_refuses_bad_input_before_creating_out(door_cases, tmp_path, capsys):
    out = tmp_path / "rep"
    for argv, needle in door_cases:
        assert _exit_code(evaluate.main, [*argv, "--scenarios", "val", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert needle in err, (argv, err)
        assert "Traceback" not in err, (argv, err)
        assert not out.exists()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc (read-only for root)")
def test_evaluate_refuses_an_unwritable_out(capsys):
    assert _exit_code(evaluate.main, ["--policies", "fixed", "--out", "/proc/servo-rep"]) == 2
    assert "--out" in capsys.readouterr().err


def test_evaluate_sac_best_and_cleans_stale_outputs(sac_run, tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "traces.png").write_bytes(b"stale")
    (out / "keep.txt").write_text("not ours")
    assert (
        evaluate.main(["--policies", "conventional", "--scenarios", "val", "--out", str(out)]) == 0
    )
    assert not (out / "traces.png").exists()  # this run draws none: no stale plot left
    assert (out / "keep.txt").exists()
    assert (out / "results.md").exists()
    capsys.readouterr()
    assert (
        evaluate.main(
            [
                "--policies",
                f"sac:{sac_run}/best/best_model.zip",
                "--scenarios",
                "val",
                "--horizon",
                "6",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert (out / "traces.png").stat().st_size > 1000
    cap = capsys.readouterr()
    assert "sac:" in cap.err
    assert "/6 [" in cap.err
    assert "sac: " in cap.out
    assert "time in zone" in cap.out


def test_evaluate_finds_the_shipped_policy_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert (
        evaluate.main(
            [
                "--policies",
                "ppo:agents/data/ppo/s1/model.zip",
                "--scenarios",
                "val",
                "--horizon",
                "4",
                "--out",
                "rep",
            ]
        )
        == 0
    )
    assert (tmp_path / "rep" / "results.csv").is_file()


def test_shipped_folder_reads_as_a_run():
    pol = LearnedPolicy.load(REPO / "agents" / "data" / "ppo/s1" / "model.zip")
    assert pol.algo == "ppo"
    assert pol.frame_stack == 4
    raw = hyperparams.read_hyperparams(REPO / "agents" / "data" / "ppo/s1" / "config.yml")
    assert raw["learning_rate"] == "lin_5e-4"
    kwargs = hyperparams.resolve(raw).model_kwargs["policy_kwargs"]
    assert kwargs["features_extractor_class"].__name__ == "SignalStats"


def test_legacy_folder_is_read_and_migrated(tmp_path):
    """A first-generation folder (stringified callables in config.yml) evaluates as it is,
    and migrate_legacy rewrites it into the current, loadable format."""
    run = tmp_path / "old"
    shutil.copytree(REPO / "agents" / "data" / "ppo/s1", run)
    legacy = {
        "algo": "ppo",
        "env_id": "servo_env/ServoTuning-v1",
        "frame_stack": 4,
        "n_envs": 32,
        "n_timesteps": 2200000,
        "policy": "MlpPolicy",
        "env_kwargs": {},
        "normalize": {"norm_obs": True, "norm_reward": False},
        "gamma": 0.3,
        "learning_rate": "<function linear_schedule.<locals>.value at 0x7f613d6b7f60>",
        "policy_kwargs": {
            "features_extractor_class": "<class 'agents.learning.features.SignalStats'>",
            "features_extractor_kwargs": {"features_dim": 256, "n_samples": 16},
            "log_std_init": -1.5,
            "net_arch": {"pi": [256, 256], "vf": [256, 256]},
        },
    }
    (run / "config.yml").write_text(yaml.safe_dump(legacy))
    (run / "args.yml").write_text(yaml.safe_dump({"hyperparams": "/tmp/ppo4.yml"}))
    assert model_set.model_set(run / "model.zip").layout == "legacy"
    assert LearnedPolicy.load(run / "model.zip").frame_stack == 4
    # the network is config.yml's (the zip's pickled one is not read): one that does not
    # fit the weights is refused, naming the mismatch
    del legacy["policy_kwargs"]["net_arch"]
    (run / "config.yml").write_text(yaml.safe_dump(legacy))
    with pytest.raises(RunError, match="size mismatch"):
        LearnedPolicy.load(run / "model.zip")
    legacy["policy_kwargs"]["net_arch"] = {"pi": [256, 256], "vf": [256, 256]}
    (run / "config.yml").write_text(yaml.safe_dump(legacy))
    assert runs_cli.main(["migrate", str(run)]) == 0
    assert model_set.model_set(run / "model.zip").layout == "ours"
    raw = hyperparams.read_hyperparams(run / "config.yml")
    assert raw["learning_rate"] == "lin_5e-4"
    assert "hyperparams" not in yaml.safe_load((run / "args.yml").read_text())
    assert not migrate.migrate_legacy(run)


# --- slow: kill test, rl-zoo3, the wheel -------------------------------------------------


def _env():
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    env.pop("PYTHONPATH", None)
    return env


@pytest.mark.slow
def test_train_survives_random_interrupts_and_resumes(tmp_path):
    """Interrupt train.py several times -- SIGINT/SIGTERM at a random moment of training,
    SIGKILL at a random moment of the process -- resuming each time from the newest
    complete model, and reach the run's total.  A graceful stop must leave a complete
    model.zip, its statistics and the signal in train_stats.json."""
    import json

    conf = _conf(tmp_path, TINY_PPO, "p.yml")
    run = tmp_path / "run"
    total = 12288
    fresh = [
        PY,
        str(REPO / "train.py"),
        "-conf",
        str(conf),
        "--out",
        str(run),
        "--timesteps",
        str(total),
        "--checkpoint-freq",
        "512",
        "--eval-freq",
        "4096",
        "--no-progress",
    ]
    resume = [
        PY,
        str(REPO / "train.py"),
        "--resume",
        str(run),
        "--no-progress",
        "--checkpoint-freq",
        "512",
        "--eval-freq",
        "4096",
    ]
    rng = np.random.default_rng(11)
    graceful = 0
    for k, sig in enumerate([signal.SIGINT, signal.SIGKILL, signal.SIGTERM]):
        argv = resume if model_set.candidates(run) else fresh
        p = subprocess.Popen(
            argv,
            cwd=tmp_path,
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        if sig == signal.SIGKILL:
            time.sleep(float(rng.uniform(1.0, 4.5)))
        else:  # wait until training runs, then a random moment into it
            for line in p.stdout:
                if line.startswith(("training", "resuming")):
                    break
            time.sleep(float(rng.uniform(0.0, 0.8)))
        p.send_signal(sig)
        out, err = p.communicate(timeout=60)
        if p.returncode == 0:  # finished before the signal: nothing left to interrupt
            break
        if sig == signal.SIGKILL:
            assert p.returncode == -signal.SIGKILL
            continue
        assert p.returncode == 128 + sig, (k, p.returncode, err[-2000:])
        assert "Traceback" not in err, err[-2000:]
        assert "saved" in out, out[-2000:]
        checked = model_set.check_set(model_set.model_set(run / "model.zip"))
        stats = json.loads((run / "train_stats.json").read_text())
        assert stats["interrupted_by_signal"] == sig
        assert stats["timesteps"] == checked.timesteps < total
        graceful += 1
    assert graceful >= 2
    # the last resume in this process: train.py's main, with nothing of the killed ones
    # but their files
    assert train.main(resume[2:]) == 0
    # SB3 completes the rollout under way (4 envs x 64 steps), as in any run
    assert total <= _steps(run) < total + 256
    assert model_set.newest_complete(run, log=lambda s: None).timesteps == _steps(run)


@pytest.mark.slow
def test_rl_zoo3_trains_with_our_yaml_and_evaluate_reads_its_run(tmp_path, capsys, monkeypatch):
    """rl-zoo3 trains from agents/hyperparams/ppo.yml as it is (SignalStats, lin_5e-4, the
    frame stack, the env options); servo-evaluate benchmarks its final and best models
    under their own labels, and refuses its checkpoint, whose statistics zoo did not keep."""
    pytest.importorskip("rl_zoo3")
    from rl_zoo3.train import train as zoo_train

    logs = tmp_path / "logs"
    # `python -m rl_zoo3.train ARGS`, run in this process (a process of its own would
    # import torch and the env once more)
    argv = [
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        "servo_env/ServoTuning-v1",
        "--gym-packages",
        "servo_env",
        "-conf",
        str(REPO / "agents/hyperparams/ppo.yml"),
        "-n",
        "512",
        "-f",
        str(logs),
        "--seed",
        "0",
        "--device",
        "cpu",
        "--eval-freq",
        "512",
        "--eval-episodes",
        "2",
        "--save-freq",
        "256",
        "-params",
        "n_envs:2",
        "n_steps:128",
        "batch_size:128",
        "n_epochs:1",
        "--env-kwargs",
        "sensors:'rig'",
    ]
    monkeypatch.chdir(REPO)
    monkeypatch.setattr(sys, "argv", argv)
    zoo_train()
    run = logs / "ppo" / "servo_env-ServoTuning-v1_1"
    model = run / "servo_env-ServoTuning-v1.zip"
    # rl-zoo3 pickles its statistics: read only once converted, with the owner's consent
    with pytest.raises(model_set.PickledRunError, match=r"migrate .* --trust"):
        LearnedPolicy.load(model)
    assert runs_cli.main(["migrate", str(run), "--trust"]) == 0
    assert (run / "servo_env-ServoTuning-v1" / "vecnormalize.pkl").is_file()  # zoo's, kept
    pol = LearnedPolicy.load(model)
    assert type(pol.model.policy.features_extractor).__name__ == "SignalStats"
    assert pol.model.policy.features_extractor.features_dim == 256  # ppo.yml's, not zoo's
    assert pol.frame_stack == 4
    assert pol.env_kwargs == {"sensors": "rig"}
    assert pol.model.learning_rate(0.5) == pytest.approx(2.5e-4)  # lin_5e-4
    rep = tmp_path / "rep"
    assert (
        evaluate.main(
            [
                "--policies",
                f"zoo={model},zoo-best={run / 'best_model.zip'},fixed",
                "--scenarios",
                "val",
                "--horizon",
                "6",
                "--out",
                str(rep),
            ]
        )
        == 0
    )
    md = (rep / "results.md").read_text()
    assert "| zoo | all |" in md
    assert "| zoo-best | all |" in md
    assert '"sensors": "rig"' in md
    assert "zoo-best: best_model.zip: rl-zoo3 keeps no statistics of its own" in md
    capsys.readouterr()
    ckpt = run / "rl_model_256_steps.zip"
    assert ckpt.is_file()
    assert _exit_code(evaluate.main, ["--policies", f"z={ckpt}", "--out", str(tmp_path / "x")]) == 2
    assert "statistics" in capsys.readouterr().err


def _tracked_copy(dst: Path) -> Path:
    files = subprocess.run(["git", "-C", str(REPO), "ls-files"], capture_output=True, text=True)
    names = files.stdout.split() if files.returncode == 0 and files.stdout else None
    if names is None:
        shutil.copytree(
            REPO,
            dst,
            ignore=shutil.ignore_patterns(".venv", "runs", "report", "__pycache__", ".git"),
        )
        return dst
    for n in names:
        (dst / n).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / n, dst / n)
    return dst


def _share_numba_cache(site: Path) -> None:
    """The checkout's numba machine code beside the unpacked wheel's identical sources.

    numba keys a cached kernel by its source file's path, time stamp and size: with the
    stamps of the checkout's files the installed copy loads the kernels the checkout
    compiled instead of compiling them again (what is tested here is the wheel's files,
    not numba's compiler).  A source whose bytes differ keeps its own stamp and compiles.
    The atlas's fitted splines (``servo_env.atlas.fit_cache``, keyed by their inputs) go
    along.
    """
    for cache in REPO.glob("*/**/__pycache__"):
        kernels = [
            *cache.glob("*.nbi"),
            *cache.glob("*.nbc"),
            *cache.glob("numba-sources.*"),
            *cache.glob("spline-*.npz"),
        ]
        pkg = cache.parent.relative_to(REPO)
        if not kernels or not (site / pkg).is_dir():
            continue
        for src in (REPO / pkg).glob("*.py"):
            dst = site / pkg / src.name
            if dst.is_file() and dst.read_bytes() == src.read_bytes():
                st = src.stat()
                os.utime(dst, ns=(st.st_atime_ns, st.st_mtime_ns))
        (site / pkg / "__pycache__").mkdir(exist_ok=True)
        for f in kernels:
            shutil.copy2(f, site / pkg / "__pycache__" / f.name)


@pytest.mark.slow
def test_wheel_ships_hyperparameters_and_the_policy(tmp_path):
    """Build the wheel (no repo on the path afterwards), unpack it, and from an empty
    directory load the YAMLs and benchmark the shipped policy with the installed code."""
    src = _tracked_copy(tmp_path / "src")
    dist = tmp_path / "dist"
    # The venv's own setuptools (torch and tensorboard pull in a recent one) saves a
    # download; a machine where it is too old for pyproject builds in isolation.
    for isolation in (["--no-build-isolation"], []):
        r = subprocess.run(
            [PY, "-m", "pip", "wheel", ".", "--no-deps", *isolation, "-q", "-w", str(dist)],
            cwd=src,
            capture_output=True,
            text=True,
            timeout=300,
        )
        if r.returncode == 0:
            break
    assert r.returncode == 0, r.stderr[-3000:]
    wheel = next(dist.glob("servo_tune-*.whl"))
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        z.extractall(site)
    _share_numba_cache(site)
    for need in (
        "agents/hyperparams/ppo.yml",
        "agents/hyperparams/sac.yml",
        "agents/data/ppo/s1/model.zip",
        "agents/data/ppo/s1/vecnormalize.npz",
        "agents/data/ppo/s1/config.yml",
        "servo_env/data/atlas.npz",
    ):
        assert need in names, need
    from agents.cards.sources import SHIPPED_FOLDERS

    for folder in SHIPPED_FOLDERS:
        assert f"agents/data/{folder}/model.zip" in names, folder
    meta = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    eps = (site / meta).read_text()
    for script in ("servo-train", "servo-evaluate", "servo-zone", "servo-bode", "servo-atlas"):
        assert f"{script} =" in eps, script
    assert any(n.endswith("licenses/LICENSE") or n.endswith("/LICENSE") for n in names)
    work = tmp_path / "elsewhere"
    work.mkdir()
    code = (
        "import agents, sys; from pathlib import Path; "
        f"assert Path(agents.__file__).is_relative_to({str(site)!r}), agents.__file__; "
        "from agents.learning.rl import load_hyperparams; "
        "assert load_hyperparams('ppo')['n_envs'] == 32; "
        "from agents.benchmark.evaluate import main; sys.exit(main(['--policies', 'fixed,ppo:"
        "agents/data/ppo/s1/model.zip', '--scenarios', 'val', '--horizon', '4', "
        "'--out', 'rep']))"
    )
    env = dict(_env(), PYTHONPATH=str(site))
    r = subprocess.run(
        [PY, "-c", code], cwd=work, env=env, capture_output=True, text=True, timeout=180
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "| ppo | all |" in (work / "rep" / "results.md").read_text()
