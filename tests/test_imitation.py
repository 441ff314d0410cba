"""The oracle's students: reward model, DAgger, and a run folder evaluate can take."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from benchmark_helpers import load_jump

from agents.learning.imitation import MarginObjective, main
from servo_env.atlas.atlas import Atlas
from servo_env.envs.sb3 import ServoTuningVecEnv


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
    lo, hi = np.log(0.05), np.log(1.5)  # the env's x0_range, log-uniform
    x0 = np.exp(lo + 0.5 * (mu.detach().numpy()[:, 0] + 1) * (hi - lo))
    pr = 0.5 * (mu.detach().numpy()[:, 1] + 1) * 0.5 * (1 - 0.06)
    m = np.clip(atlas.margin(x0, pr, *cond.T), -10, 3)
    travel = 0.5 * np.abs(mu.detach().numpy() - u_prev.numpy()).sum(axis=1)
    assert float(loss.detach()) == pytest.approx(float(np.mean(-m + 0.1 * travel)), abs=1e-9)
    loss.backward()
    step = mu.detach() - 0.05 * mu.grad / mu.grad.norm()
    assert float(obj(step, cond, u_prev)) < float(loss.detach())


def test_margin_objective_sags_the_relief_only_where_the_env_does():
    """The env sags the relief setting only under oscillating flow (v_amp > 0): at a
    steady condition (v_amp = 0) the objective scores the dial's own p_r, and the
    action map's sag and travel give the same numbers on torch as on numpy."""
    env = ServoTuningVecEnv(num_envs=2, relief_sag=0.06)
    obj = MarginObjective(env)
    atlas = Atlas.load()
    cond = np.array([[0.15, 0.0, 0.058, 45.0], [0.2, 0.12, 0.1, 55.0]])
    mu = torch.tensor([[0.3, -0.5], [-0.2, 0.1]], dtype=torch.float64)
    lo, hi = np.log(0.05), np.log(1.5)
    x0 = np.exp(lo + 0.5 * (mu.numpy()[:, 0] + 1) * (hi - lo))
    pr = 0.5 * (mu.numpy()[:, 1] + 1) * 0.5 * np.array([1.0, 1 - 0.06])
    m = np.clip(atlas.margin(x0, pr, *cond.T), -10, 3)
    assert float(obj(mu, cond, mu)) == pytest.approx(float(np.mean(-m)), abs=1e-9)

    amap = obj.actions
    sag = amap.sag_factor(torch.as_tensor(cond[:, 1]))
    assert sag.dtype == torch.float64
    np.testing.assert_array_equal(sag.numpy(), amap.sag_factor(cond[:, 1]))
    u_old = np.array([[0.0, 0.0], [0.5, -1.0]])
    np.testing.assert_array_equal(
        amap.travel(mu, torch.as_tensor(u_old)).numpy(), amap.travel(mu.numpy(), u_old)
    )


def test_margin_objective_follows_the_env_reward_and_refuses_a_numpy_one():
    """With reward="gain_subject_to_peak" the objective is that reward (not the zone
    margin's); a reward without torch support is refused, naming it."""
    from servo_env.envs.reward import RewardFunction

    env = ServoTuningVecEnv(num_envs=2, reward="gain_subject_to_peak")
    obj = MarginObjective(env)
    atlas = Atlas.load()
    cond = np.array([[0.15, 0.1, 0.058, 45.0], [0.2, 0.12, 0.1, 55.0]])
    mu = torch.tensor([[0.3, -0.5], [-0.2, 0.1]], dtype=torch.float64)
    lo, hi = np.log(0.05), np.log(1.5)
    x0 = np.exp(lo + 0.5 * (mu.numpy()[:, 0] + 1) * (hi - lo))
    pr = 0.5 * (mu.numpy()[:, 1] + 1) * 0.5
    q = atlas.query(x0, pr, *cond.T)
    r = np.clip(np.where(q["peak_margin"] >= 0, q["gain_advantage"], q["peak_margin"]), -10, 6)
    assert float(obj(mu, cond, mu)) == pytest.approx(float(np.mean(-r)), abs=1e-9)

    class NumpyOnly(RewardFunction):
        name = "numpy_only"

        def __call__(self, q, travel):
            return np.asarray(q["margin"]) - travel

        @property
        def reward_range(self):
            return (-np.inf, np.inf)

    with pytest.raises(ValueError, match=r"NumpyOnly.*not differentiable"):
        MarginObjective(ServoTuningVecEnv(num_envs=1, reward=NumpyOnly()))


@pytest.mark.slow
def test_student_run_folder_trains_and_evaluates(tmp_path):
    """A tiny DAgger run writes a run folder that servo-evaluate loads as a PPO run."""
    from agents.benchmark import evaluate

    out = tmp_path / "student"
    assert (
        main(
            [
                "--out",
                str(out),
                "--rounds",
                "2",
                "--steps-per-round",
                "6",
                "--epochs",
                "1",
                "--seed",
                "3",
            ]
        )
        == 0
    )
    for f in ("model.zip", "vecnormalize.npz", "config.yml", "args.yml", "train_stats.json"):
        assert (out / f).is_file(), f
    rep = tmp_path / "rep"
    assert (
        evaluate.main(
            [
                "--policies",
                f"student=ppo:{out}/model.zip",
                "--scenarios",
                "val",
                "--horizon",
                "5",
                "--out",
                str(rep),
            ]
        )
        == 0
    )
    assert "| student | all |" in (rep / "results.md").read_text()
    with pytest.raises(SystemExit):
        main(["--out", str(out)])  # already holds a model


def test_identified_signals_reads_load_and_damping_from_the_stacked_window():
    """The extractor's least squares on a 4-frame window of steady scenarios: gamma within
    12 % (the oil's effect on it is a factor of 1.6 over 30-60 degC), t_l within 0.02,
    offset and amplitude within 0.005; the features are finite."""
    from stable_baselines3.common.vec_env import VecFrameStack

    from agents.learning.features import IdentifiedSignals
    from servo_env.model.oil import params_at_temperature
    from servo_env.scenarios.scenario import Scenario

    conds = [
        (0.15, 0.10, 0.058, 45.0, 0.5),
        (0.25, 0.10, 0.15, 33.0, 0.3),
        (0.12, 0.08, 0.0, 58.0, 0.9),
    ]
    scen = [
        Scenario.constant(v_off=a, v_amp=b, t_l=c, temperature=t, w=w) for a, b, c, t, w in conds
    ]
    base = ServoTuningVecEnv(num_envs=3, scenarios=scen, initial_tuning="nominal")
    base.seed(0)
    base.set_options([{"scenario": i} for i in range(3)])
    env = VecFrameStack(base, 4)
    obs = env.reset()
    for _ in range(6):
        obs, *_ = env.step(np.zeros((3, 2), np.float32))
    ext = IdentifiedSignals(env.observation_space, n_samples=16, features_dim=8)
    x = torch.as_tensor(obs)
    est = ext.identify(x).numpy()
    gamma = params_at_temperature(np.array([c[3] for c in conds])).gamma
    np.testing.assert_allclose(est[:, 0], gamma, rtol=0.12)
    np.testing.assert_allclose(est[:, 1], [c[2] for c in conds], atol=0.02)
    np.testing.assert_allclose(est[:, 2], [c[0] for c in conds], atol=0.005)
    np.testing.assert_allclose(est[:, 3], [c[1] for c in conds], atol=0.005)
    assert torch.isfinite(ext(x)).all()


def test_short_windows_name_a_jumped_load_that_the_whole_window_averages():
    """A load step 0.02 -> 0.2 inside the window: the newest interval's fit names the new
    load within 0.01 at once, while the whole window's is off by more than 0.05 (it fits
    one constant load across the step); once the window is past the step every fit
    agrees.  ``windows=(4,)`` is the default extractor, value for value."""
    from stable_baselines3.common.vec_env import VecFrameStack

    from agents.learning.features import IdentifiedSignals

    step = load_jump((0.02, 0.2), 0.8)
    base = ServoTuningVecEnv(num_envs=1, scenarios=[step], initial_tuning="nominal")
    base.seed(0)
    base.set_options([{"scenario": 0}])
    env = VecFrameStack(base, 4)
    obs = env.reset()
    ext = IdentifiedSignals(
        env.observation_space, n_samples=16, features_dim=8, windows=(1, 2, 4), ramp=True
    )
    default = IdentifiedSignals(env.observation_space, n_samples=16, features_dim=8)
    four = IdentifiedSignals(env.observation_space, n_samples=16, features_dim=8, windows=(4,))
    t_l = []
    for _ in range(12):
        obs, *_ = env.step(np.zeros((1, 2), np.float32))
        x = torch.as_tensor(obs)
        t_l.append(ext.identify(x).numpy()[0, [1, 5, 9, 13]])  # windows 1, 2, 4; ramp
        np.testing.assert_array_equal(four.identify(x).numpy(), default.identify(x).numpy())
    t_l = np.array(t_l)
    jump = int(np.argmax(t_l[:, 0] > 0.1))  # the first interval after the step
    assert 5 <= jump <= 10
    assert abs(t_l[jump, 0] - 0.2) < 0.01
    assert abs(t_l[jump + 1, 2] - 0.2) > 0.05  # the whole window straddles it
    np.testing.assert_allclose(t_l[jump + 3], 0.2, atol=0.01)
    np.testing.assert_allclose(t_l[jump - 1, :3], 0.02, atol=0.01)
    with pytest.raises(ValueError, match=r"windows must each be in \[1, 4\]"):
        IdentifiedSignals(env.observation_space, n_samples=16, windows=(5,))


def test_margin_objective_shares_travel_over_its_horizon_and_caches_the_splines():
    """``horizon`` H divides the travel term alone: loss_1 - loss_H = 0.1 (1 - 1/H) mean
    travel; the precomputed splines give the same loss to the last bit."""
    env = ServoTuningVecEnv(num_envs=2)
    cond = np.array([[0.15, 0.1, 0.058, 45.0], [0.2, 0.12, 0.1, 55.0]])
    mu = torch.tensor([[0.3, -0.5], [-0.2, 0.1]], dtype=torch.float64)
    u_prev = torch.tensor([[-0.3, 0.5], [0.0, 0.0]], dtype=torch.float64)
    one, eight = MarginObjective(env), MarginObjective(env, horizon=8)
    travel = 0.5 * np.abs((mu - u_prev).numpy()).sum(axis=1).mean()
    diff = float(one(mu, cond, u_prev) - eight(mu, cond, u_prev))
    assert diff == pytest.approx(0.1 * (1 - 1 / 8) * travel, rel=1e-9)
    cached = eight.slices(cond, torch.float64)
    assert float(eight(mu, cond, u_prev, cached)) == float(eight(mu, cond, u_prev))
    with pytest.raises(ValueError, match="horizon must be an integer >= 1"):
        MarginObjective(env, horizon=0)


def test_a_causal_teacher_labels_what_zone_mpc_does_on_the_same_episodes():
    """With the teacher acting (beta 1, no noise) DAgger's rollout is zone-mpc's own
    episode: each label equals the action zone-mpc, run alone on an env of the same
    seed, takes at that step, and the labels follow the student's trajectory otherwise
    (beta 0: they differ from zone-mpc's path, and the teacher still sees every step)."""
    from agents.common import registry
    from agents.learning import imitation, teachers
    from agents.learning.rl import algo_class, make_vec_env

    venv = make_vec_env(2, 5, normalize=None)
    model = algo_class("ppo")("MlpPolicy", venv, seed=0, device="cpu", n_steps=8, batch_size=8)
    teacher = teachers.make_teacher(venv.unwrapped, "zone-mpc")
    data = imitation.collect(model, venv, teacher, 6, 1.0, np.random.default_rng(0), {})

    again = make_vec_env(2, 5, normalize=None)  # the same episodes, zone-mpc alone
    again.seed(0)  # as SB3's model(seed=0) seeds its env
    frame = teacher.layout.frame_size
    obs = again.reset()
    mpc = registry.make("zone-mpc", again.unwrapped)
    starts = np.ones(2, dtype=bool)
    want = []
    for _ in range(6):
        act, _ = mpc.predict(obs[:, -frame:], episode_start=starts)
        want.append(act)
        obs, _, starts, _ = again.step(act.astype(np.float32))
    np.testing.assert_allclose(data["teacher"], np.concatenate(want), atol=1e-6)
    np.testing.assert_allclose(data["u_prev"][2:], np.concatenate(want)[:-2], atol=1e-6)

    state: dict = {}
    alone = imitation.collect(model, venv, teacher, 6, 0.0, np.random.default_rng(0), state)
    assert np.abs(alone["u_prev"][2:] - alone["teacher"][:-2]).max() > 0.05
    with pytest.raises(ValueError, match="teacher must be one of"):
        teachers.make_teacher(venv.unwrapped, "zone-planner")
