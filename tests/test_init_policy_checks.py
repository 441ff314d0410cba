"""``servo-train --init-policy``: what the policy must share with the new run (issue 32).

Reproductions: a ServoTracking-v0 policy and a policy of another frame stack were both
accepted into a ServoTuning run (the tracking one trained 64 steps and wrote a run).
Each case here is refused (``servo-train``: exit code 2 before the run folder exists)
with a message naming the mismatch.  Each costs one load of a shipped model and at most
one small network (2-3 s).
"""

from __future__ import annotations

import pytest

from agents.common.paths import DATA
from agents.learning import start, train

PPO = DATA / "ppo" / "s1" / "model.zip"  # frame_stack 4, 4 x 66 observations
TRACKING = DATA / "ppo_tracking" / "s1" / "best" / "best_model.zip"


def _refusal(tmp_path, capsys, *argv) -> str:
    out = tmp_path / "out"
    base = ["--out", str(out), "--timesteps", "64", "--n-envs", "2", "--no-progress"]
    with pytest.raises(SystemExit) as e:
        train.main([*base, *argv])
    assert e.value.code == 2
    assert not out.exists()
    return capsys.readouterr().err


def test_a_policy_of_another_env_is_refused(tmp_path, capsys):
    err = _refusal(tmp_path, capsys, "--init-policy", str(TRACKING))
    assert "--init-policy" in err
    assert "servo_env/ServoTracking-v0, not servo_env/ServoTuning-v1" in err


def test_a_policy_of_another_frame_stack_is_refused(tmp_path, capsys):
    err = _refusal(tmp_path, capsys, "--init-policy", str(PPO), "-params", "frame_stack:2")
    assert "frame_stack 4, the new run has frame_stack 2" in err


def test_a_policy_of_another_observation_shape_is_refused():
    """The oil temperature as one more observation: 4 x 67 values, not the model's 4 x 66.

    (servo-train's own network, SignalStats, refuses such frames itself; a plain MLP would
    take any width, so the check of the shapes is what stands in its way.)
    """
    from stable_baselines3 import PPO as SB3PPO

    from agents.learning.rl import make_vec_env

    venv = make_vec_env(
        2, 7, frame_stack=4, normalize=None, env_kwargs={"observe_temperature": True}
    )
    model = SB3PPO("MlpPolicy", venv, n_steps=16, batch_size=32, device="cpu")
    with pytest.raises(ValueError, match=r"shape \(264,\), this run's are \(268,\)"):
        start.load_policy_weights(model, PPO)
    venv.close()
