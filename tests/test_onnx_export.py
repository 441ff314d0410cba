"""python -m agents.export: the ONNX graph acts as the torch policy, and runs without this project.

Each shipped PPO folder is exported and run by onnxruntime on 1,000 observations
recorded from its env under its own torch policy (``agents.export.record``: SB3's
frame stack, VecNormalize and deterministic predict); the actions must agree within
1e-5.  The record spans an episode's end (250 steps of 4 envs, episodes of 200), so
the stack's reset to zeros is exercised too (``ppo/s1``, in the fast path); every folder
in a slow test, on 20 envs of 50 steps.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest

from agents.export import __main__ as cli
from agents.export.graph import ControllerGraph, refusal
from agents.export.onnx_file import GRAPH, SIDECAR, export
from agents.export.record import record
from agents.learning.rl import LearnedPolicy

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "agents" / "data"
EXAMPLE = ROOT / "docs" / "examples" / "onnx_controller.py"
SHIPPED = [f"ppo/s{i}" for i in range(1, 6)] + [f"ppo_rig/s{i}" for i in range(1, 6)]
SHIPPED += [f"ppo_tracking/s{i}" for i in range(1, 6)] + [f"policy/s{i}" for i in range(1, 6)]
TOLERANCE = 1e-5  # float32 networks; the normalisation is float64 on both sides
STEPS, ENVS = 250, 4  # 1,000 observations, each env past its 200-step episode


def _session(path: Path):
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def onnx_actions(graph: Path, rec: dict) -> np.ndarray:
    """The graph's actions over a record, one control step at a time, the stack carried."""
    sess = _session(graph)
    steps, n, _ = rec["obs"].shape
    width = sess.get_inputs()[1].shape[1]
    stack = np.zeros((n, width), np.float32)
    out = np.zeros_like(rec["action"])
    for t in range(steps):
        stack[rec["episode_start"][t]] = 0.0
        out[t], stack = sess.run(["action", "stack_out"], {"obs": rec["obs"][t], "stack": stack})
    return out


def _exported(
    folder: str, out: Path, steps: int = STEPS, envs: int = ENVS
) -> tuple[LearnedPolicy, dict, Path]:
    policy = cli.load(str(DATA / folder))
    rec = record(policy, steps, envs, seed=0)
    export(policy, out)
    return policy, rec, out


@pytest.fixture(scope="module")
def ppo_s1(tmp_path_factory):
    return _exported("ppo/s1", tmp_path_factory.mktemp("onnx") / "ppo_s1")


def test_onnx_actions_equal_torch_on_recorded_observations(ppo_s1):
    _, rec, out = ppo_s1
    # the record crosses episode ends (each env's step 200), and the actions move
    assert rec["episode_start"][1:].any()
    assert rec["action"].std(axis=(0, 1)).min() > 1e-3
    got = onnx_actions(out / GRAPH, rec)
    assert np.abs(got - rec["action"]).max() <= TOLERANCE


def test_graph_is_small_and_its_sidecar_names_its_tensors(ppo_s1):
    policy, _, out = ppo_s1
    assert (out / GRAPH).stat().st_size < 1_000_000  # issue 31's target for a controller
    side = json.loads((out / SIDECAR).read_text())
    model = onnx.load(str(out / GRAPH))
    onnx.checker.check_model(model, full_check=True)
    assert side["opset"] == model.opset_import[0].version
    f32 = onnx.TensorProto.FLOAT
    for kind, values in (("inputs", model.graph.input), ("outputs", model.graph.output)):
        assert list(side[kind]) == [v.name for v in values]
        for v in values:
            dims = [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim]
            assert side[kind][v.name]["shape"] == dims
            assert v.type.tensor_type.elem_type == f32
            assert side[kind][v.name]["dtype"] == "float32"
    obs = side["observation"]
    assert obs["frame_size"] * obs["frame_stack"] == side["inputs"]["stack"]["shape"][1]
    assert obs["elements"]["u"]["slice"] == [64, 66]  # 4 signals of 16 samples, then u
    assert side["env"] == {"id": policy.checked.info.env_id, "options": policy.env_kwargs}
    assert side["source"]["timesteps"] == policy.checked.timesteps


def test_graph_batches_rows_independently(ppo_s1):
    """One call on a batch of 1,000 (observation, stack) pairs gives each row's action."""
    policy, rec, out = ppo_s1
    graph = ControllerGraph.of(policy)
    steps, n, f = rec["obs"].shape
    # the stacks the controller carried: the torch module's own, step by step
    import torch

    stacks = np.zeros((steps, n, graph.k * f), np.float32)
    s = torch.zeros(n, graph.k * f)
    with torch.no_grad():
        for t in range(steps):
            s[torch.as_tensor(rec["episode_start"][t])] = 0.0
            stacks[t] = s.numpy()
            _, s = graph(torch.as_tensor(rec["obs"][t]), s)
    a, _ = _session(out / GRAPH).run(
        None, {"obs": rec["obs"].reshape(-1, f), "stack": stacks.reshape(steps * n, -1)}
    )
    assert np.abs(a - rec["action"].reshape(-1, 2)).max() <= TOLERANCE


GUARD = """
import runpy, sys
BLOCKED = {"torch", "servo_env", "agents", "stable_baselines3", "gymnasium", "numba"}
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"{name} is blocked: the example must not need it")
sys.meta_path.insert(0, Block())
sys.argv = [sys.argv[1], *sys.argv[2:]]
try:
    runpy.run_path(sys.argv[0], run_name="__main__")
finally:
    loaded = sorted(m for m in sys.modules if m.partition(".")[0] in BLOCKED)
    print("loaded:", loaded)
"""


def test_example_runs_with_numpy_and_onnxruntime_alone(ppo_s1, tmp_path):
    _, rec, out = ppo_s1
    npz = tmp_path / "obs.npz"
    np.savez(npz, **rec)
    r = subprocess.run(
        [sys.executable, "-c", GUARD, str(EXAMPLE), str(out), str(npz)],
        capture_output=True,
        text=True,
        cwd=tmp_path,  # not the repo: nothing of it on the path but what is installed
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert "loaded: []" in r.stdout
    assert "1000 observations" in r.stdout
    assert "max |onnx - torch|" in r.stdout


def test_example_fails_on_actions_that_differ(ppo_s1, tmp_path):
    _, rec, out = ppo_s1
    npz = tmp_path / "obs.npz"
    np.savez(npz, **{**rec, "action": rec["action"] + 1e-4})
    r = subprocess.run(
        [sys.executable, str(EXAMPLE), str(out), str(npz)], capture_output=True, timeout=60
    )
    assert r.returncode == 1


@pytest.mark.parametrize("folder", ["residual_mpc/s1", "student_mpc/s1"])
def test_residual_runs_are_refused_naming_zone_mpc(folder, tmp_path, capsys):
    assert cli.main(["onnx", str(DATA / folder), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "residual" in err
    assert "zone-mpc" in err
    assert not (tmp_path / "x").exists()


def test_recurrent_policy_is_refused():
    from sb3_contrib import RecurrentPPO

    from servo_env.envs.sb3 import ServoTuningVecEnv

    policy = cli.load(str(DATA / "ppo" / "s1"))
    venv = ServoTuningVecEnv(num_envs=1)
    model = RecurrentPPO("MlpLstmPolicy", venv, n_steps=8, device="cpu")
    why = refusal(LearnedPolicy(model, policy.checked, "recurrentppo"))
    assert why is not None
    assert "recurrent" in why


def test_missing_run_is_a_usage_error(tmp_path, capsys):
    assert cli.main(["onnx", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    assert "neither a model zip nor a run folder" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cli.main(["record", str(DATA / "ppo" / "s1"), "--out", str(tmp_path / "x.txt")])
    assert e.value.code == 2


@pytest.mark.slow
@pytest.mark.parametrize("folder", SHIPPED)
def test_every_shipped_ppo_policy_exports_exactly(folder, tmp_path):
    """1,000 observations of each, as 20 envs of 50 steps: the episode's end and the stack's
    reset are ``ppo/s1``'s test; the control steps, not the observations, cost the time."""
    _, rec, out = _exported(folder, tmp_path / "graph", steps=50, envs=20)
    assert (out / GRAPH).stat().st_size < 1_000_000
    assert np.abs(onnx_actions(out / GRAPH, rec) - rec["action"]).max() <= TOLERANCE


@pytest.mark.slow
def test_sac_run_exports_its_squashed_mean(tmp_path):
    """A tiny SAC run (rl-zoo3's format, a few dozen gradient steps): tanh, then the box."""
    import yaml
    from run_helpers import TINY_SAC

    from agents.learning import train

    hp = {k: {**v, "n_timesteps": 320, "learning_starts": 256} for k, v in TINY_SAC.items()}
    conf = tmp_path / "sac.yml"
    conf.write_text(yaml.safe_dump(hp))
    run = tmp_path / "run"
    argv = ["--algo", "sac", "-conf", str(conf), "--out", str(run), "--eval-freq", "-1"]
    assert train.main([*argv, "--checkpoint-freq", "-1", "--no-progress"]) == 0
    _, rec, out = _exported(str(run), tmp_path / "graph")
    assert json.loads((out / SIDECAR).read_text())["source"]["algo"] == "sac"
    assert np.abs(onnx_actions(out / GRAPH, rec) - rec["action"]).max() <= TOLERANCE


def test_zoo_order_normalise_then_stack(ppo_s1, tmp_path):
    """rl-zoo3's order: one frame's statistics, each frame normalised, then stacked.

    ppo/s1's model with statistics of one frame (its newest frame's) saved as the run's
    file: ``LearnedPolicy.wrap`` then stacks normalised frames (zeros at a reset are
    normalised zeros), and the graph must too.
    """
    import dataclasses

    from agents.runs.statistics import read_stats

    policy, _, _ = ppo_s1
    stats = read_stats(policy.checked.ms.vecnormalize)  # a copy of the statistics
    f = policy.model.observation_space.shape[0] // policy.frame_stack
    one = dataclasses.replace(
        stats, obs_mean=stats.obs_mean[-f:].copy(), obs_var=stats.obs_var[-f:].copy()
    )
    one.save(tmp_path / "vecnormalize.npz")
    ms = dataclasses.replace(policy.checked.ms, vecnormalize=tmp_path / "vecnormalize.npz")
    zoo = LearnedPolicy(
        policy.model, dataclasses.replace(policy.checked, ms=ms, vecnormalize=one), "ppo"
    )
    graph = ControllerGraph.of(zoo)
    assert not graph.stack_first
    rec = record(zoo, 210, 2, seed=3)  # past one episode end
    export(zoo, tmp_path / "graph")
    side = json.loads((tmp_path / "graph" / SIDECAR).read_text())
    assert side["observation"]["normalisation"]["order"] == "normalise, then stack"
    assert np.abs(onnx_actions(tmp_path / "graph" / GRAPH, rec) - rec["action"]).max() <= TOLERANCE
