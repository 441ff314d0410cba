"""``servo-train --init-policy``: a new run whose policy starts at another run's weights."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml
from stable_baselines3 import PPO

from agents.common.paths import DATA
from agents.learning import start, train
from agents.learning.rl import make_vec_env
from agents.learning.warmup import warm_up_critic
from agents.runs import errors, hyperparams

STUDENT = DATA / "student_mpc" / "s1" / "model.zip"
# An RL fine-tune of the shipped student (its residual, features and network, so that its
# weights fit; small PPO updates and a critic warm-up); `finetune` writes it as a YAML.
FINETUNE_HP = {
    "n_envs": 16,
    "critic_warmup": 10,
    "n_timesteps": 200000,
    "policy": "MlpPolicy",
    "frame_stack": 4,
    "normalize": False,
    "residual": "dict(scale=0.25, base='zone-mpc', input_fit=True, load_ramp=True)",
    "n_steps": 256,
    "batch_size": 1024,
    "n_epochs": 5,
    "gamma": 0.7,
    "gae_lambda": 0.9,
    "learning_rate": "lin_1e-4",
    "clip_range": 0.1,
    "ent_coef": 0.0,
    "max_grad_norm": 0.5,
    "policy_kwargs": (
        "dict(features_extractor_class=importlib.import_module('agents.learning.features')"
        ".IdentifiedSignals, features_extractor_kwargs=dict(n_samples=16, features_dim=256, "
        "extras=6), net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-2.5)"
    ),
}


@pytest.fixture
def finetune(tmp_path):
    """FINETUNE_HP as a run's ``--conf-file``."""
    path = tmp_path / "student_mpc_finetune.yml"
    path.write_text(yaml.safe_dump({"servo_env/ServoTuning-v1": FINETUNE_HP}))
    return path


def _exit_code(argv) -> int:
    with pytest.raises(SystemExit) as e:
        train.main(argv)
    return int(e.value.code)


def _model(overrides=None):
    res = hyperparams.resolve({**FINETUNE_HP, "n_envs": 2, "batch_size": 512, **(overrides or {})})
    venv = make_vec_env(
        2, 7, frame_stack=res.frame_stack, normalize=res.normalize, residual=res.residual
    )
    model = PPO(res.policy, venv, seed=7, device="cpu", **res.model_kwargs)
    return model, venv


def test_the_new_policy_acts_as_the_student_with_its_own_noise():
    model, venv = _model()
    student = PPO.load(str(STUDENT), device="cpu")
    obs = venv.reset()
    before, _ = model.predict(obs, deterministic=True)
    start.load_policy_weights(model, STUDENT)
    after, _ = model.predict(obs, deterministic=True)
    want, _ = student.predict(obs, deterministic=True)
    # a fresh policy acts otherwise, so the equality below is the weights' doing
    assert not np.allclose(before, want)
    np.testing.assert_array_equal(after, want)
    value = model.policy.predict_values(model.policy.obs_to_tensor(obs)[0])
    expect = student.policy.predict_values(student.policy.obs_to_tensor(obs)[0])
    np.testing.assert_array_equal(value.detach().numpy(), expect.detach().numpy())
    # the exploration noise is the fine-tune's (log_std_init -2.5), not the student's
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), -2.5)
    assert not np.allclose(student.policy.log_std.detach().numpy(), -2.5)
    venv.close()


def test_a_policy_of_another_shape_is_refused_by_name():
    arch = (
        "dict(features_extractor_class=importlib.import_module('agents.learning.features')"
        ".IdentifiedSignals, features_extractor_kwargs=dict(n_samples=16, features_dim=256,"
        " extras=6), net_arch=dict(pi=[64, 64], vf=[256, 256]), log_std_init=-2.5)"
    )
    model, venv = _model({"policy_kwargs": arch})
    with pytest.raises(ValueError, match=r"other shapes \[.*mlp_extractor\.policy_net"):
        start.load_policy_weights(model, STUDENT)
    venv.close()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--resume", str(STUDENT)], "--init-policy starts a new run"),
        (["--init-policy", "/nonexistent/model.zip"], "--init-policy: no model"),
        (
            ["-params", "residual:\"dict(scale=0.1, base='zone-mpc')\""],
            "its action would mean another thing",
        ),
    ],
)
def test_refusals_come_before_anything_is_written(tmp_path, capsys, argv, needle, finetune):
    out = tmp_path / "out"
    args = ["--conf-file", str(finetune), "--out", str(out), "--timesteps", "64"]
    if "--init-policy" not in argv:
        args += ["--init-policy", str(STUDENT)]
    assert _exit_code([*args, *argv]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


def test_the_critic_warm_up_fits_the_value_and_leaves_the_actor():
    model, venv = _model({"n_steps": 128, "batch_size": 64})
    start.load_policy_weights(model, STUDENT)
    obs = venv.reset()
    actor = {k: v.clone() for k, v in model.policy.state_dict().items() if "value" not in k}
    out = warm_up_critic(model, 4)
    assert out["steps"] == 4 * 128 * 2
    assert model.num_timesteps == 0  # the run's budget is PPO's own
    after = model.policy.state_dict()
    for k, v in actor.items():
        assert torch.equal(after[k], v), k
    acts, _ = model.predict(obs, deterministic=True)
    want, _ = PPO.load(str(STUDENT), device="cpu").predict(obs, deterministic=True)
    np.testing.assert_array_equal(acts, want)
    # a constant critic explains none of the returns' variance (1 - Var(G - c) / Var(G)
    # = 0); fitted on the policy's own returns, it explains part of them
    assert all(e > 0.1 for e in out["explained_variance"][1:])
    venv.close()


@pytest.mark.parametrize("bad", [-1, 1.5, True, 1001, "3"])
def test_critic_warmup_is_a_count_of_rollouts(bad):
    with pytest.raises(errors.RunError, match=r"critic_warmup must be an integer in \[0, 1000\]"):
        hyperparams.resolve({**FINETUNE_HP, "critic_warmup": bad})
