"""The oracle's students: reward model, DAgger, and a run folder evaluate can take."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.imitation import MarginObjective, main
from servo_env.atlas import Atlas
from servo_env.sb3_vec_env import ServoTuningVecEnv


def test_margin_objective_is_the_env_reward_of_the_action():
    """At a clipped-inside action the objective is -(clip(margin) - 0.1 travel) of the
    atlas at the mapped tuning; its gradient points uphill in margin."""
    env = ServoTuningVecEnv(num_envs=2, relief_sag=0.06)
    obj = MarginObjective(env)
    atlas = Atlas.load()
    cond = np.array([[0.15, 0.1, 0.058, 45.0], [0.2, 0.12, 0.1, 55.0]])
    mu = torch.tensor([[0.3, -0.5], [-0.2, 0.1]], dtype=torch.float64, requires_grad=True)
    u_prev = torch.tensor([[0.3, -0.5], [0.0, 0.0]], dtype=torch.float64)
    loss = obj(mu, cond, u_prev)
    x0 = np.exp(obj.lx[0] + 0.5 * (mu.detach().numpy()[:, 0] + 1) * (obj.lx[1] - obj.lx[0]))
    pr = 0.5 * (mu.detach().numpy()[:, 1] + 1) * 0.5 * (1 - 0.06)
    m = np.clip(atlas.margin(x0, pr, *cond.T), -10, 3)
    travel = 0.5 * np.abs(mu.detach().numpy() - u_prev.numpy()).sum(axis=1)
    assert float(loss) == pytest.approx(float(np.mean(-m + 0.1 * travel)), abs=1e-9)
    loss.backward()
    step = mu.detach() - 0.05 * mu.grad / mu.grad.norm()
    assert float(obj(step, cond, u_prev)) < float(loss)


@pytest.mark.slow
def test_student_run_folder_trains_and_evaluates(tmp_path):
    """A tiny DAgger run writes a run folder that servo-evaluate loads as a PPO run."""
    import evaluate

    out = tmp_path / "student"
    assert main(["--out", str(out), "--rounds", "2", "--steps-per-round", "6", "--epochs",
                 "1", "--seed", "3"]) == 0
    for f in ("model.zip", "vecnormalize.pkl", "config.yml", "args.yml", "train_stats.json"):
        assert (out / f).is_file(), f
    rep = tmp_path / "rep"
    assert evaluate.main(["--policies", f"student=ppo:{out}/model.zip", "--scenarios", "val",
                          "--horizon", "5", "--out", str(rep)]) == 0
    assert "| student | all |" in (rep / "results.md").read_text()
    with pytest.raises(SystemExit):
        main(["--out", str(out)])  # already holds a model
