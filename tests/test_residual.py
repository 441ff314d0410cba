"""Residual RL on zone-adaptive: at zero correction the wrapped env *is* zone-adaptive."""

import numpy as np
import pytest
import yaml
from run_helpers import TINY_PPO

from agents.baselines.controllers import ZoneAdaptiveController
from agents.learning import start, train
from agents.learning.residual import EXTRAS, ResidualTuning
from agents.learning.rl import LearnedPolicy
from agents.runs.errors import RunError
from agents.runs.hyperparams import resolve
from servo_env.envs.sb3 import ServoTuningVecEnv

RAW = 4 * 16 + 2


def fresh(n=3, seed=11, **kw):
    env = ServoTuningVecEnv(num_envs=n, **kw)
    env.seed(seed)
    return env


@pytest.mark.parametrize("kw", [{}, {"sensors": "rig", "rate_limits": (0.5, 0.2)}])
def test_zero_correction_is_zone_adaptive_step_for_step(kw):
    plain = fresh(**kw)
    ctrl = ZoneAdaptiveController(plain)
    obs, starts = plain.reset(), np.ones(3, bool)
    wrapped = ResidualTuning(fresh(**kw), scale=0.5)
    wobs = wrapped.reset()
    assert wobs.shape == (3, RAW + EXTRAS)
    for _ in range(12):
        act, _ = ctrl.predict(obs, episode_start=starts)
        # the base it shows the policy is the action zone-adaptive takes
        np.testing.assert_array_equal(wobs[:, RAW : RAW + 2], act)
        np.testing.assert_array_equal(wobs[:, :RAW], obs)
        obs, r, starts, _ = plain.step(act)
        wobs, wr, _, _ = wrapped.step(np.zeros((3, 2)))
        np.testing.assert_array_equal(wr, r)


def test_the_correction_is_scaled_and_clipped():
    wrapped = ResidualTuning(fresh(n=2), scale=0.25)
    obs = wrapped.reset()
    base = obs[:, RAW : RAW + 2].astype(np.float64)
    _, _, _, infos = wrapped.step(np.array([[1.0, -1.0], [10.0, 10.0]]))
    want = np.clip(base + 0.25 * np.array([[1.0, -1.0], [10.0, 10.0]]), -1, 1)
    core = wrapped.venv.core
    np.testing.assert_allclose(core.u, want, atol=1e-12)
    assert infos[0]["tuning"]["x0"] == pytest.approx(float(core.actions.x0(want[0, 0])))


@pytest.mark.parametrize("scale", [0, -0.1, 2.5, True, "0.3"])
def test_a_bad_scale_is_refused_by_name(scale):
    with pytest.raises(ValueError, match=r"residual scale must be a number in \(0, 2\]"):
        ResidualTuning(fresh(n=1), scale=scale)
    with pytest.raises(RunError, match="residual"):
        resolve({"residual": {"scale": scale}})
    with pytest.raises(RunError, match="residual must be a mapping of scale"):
        resolve({"residual": {"scale": 0.2, "gain": 1}})


def test_a_residual_run_trains_starts_at_zero_and_evaluates_wrapped(tmp_path):
    conf = {k: dict(v) for k, v in TINY_PPO.items()}
    hp = conf["servo_env/ServoTuning-v1"]
    hp["residual"] = "dict(scale=0.25)"
    kw = hp["policy_kwargs"]
    hp["policy_kwargs"] = kw.replace("features_dim=32)", "features_dim=32, extras=6)")
    path = tmp_path / "res.yml"
    path.write_text(yaml.safe_dump(conf))
    out = tmp_path / "run"
    args = ["--conf-file", str(path), "--timesteps", "256", "--out", str(out)]
    args += ["--eval-freq", "-1", "--checkpoint-freq", "-1", "--no-progress"]
    train.main(args)
    pol = LearnedPolicy.load(out / "model.zip")
    assert pol.checked.info.resolved.residual == {"scale": 0.25, "base": "zone-adaptive"}
    env = pol.wrap(fresh(n=2))
    assert isinstance(env.venv.venv, ResidualTuning)  # frame stack, then normalize
    obs = env.reset()
    assert obs.shape == (2, 4 * (RAW + EXTRAS))
    act, _ = pol.predict(obs)
    assert act.shape == (2, 2)
    # a new run's mean correction is exactly zero
    model = pol.model.__class__("MlpPolicy", env, **{"n_steps": 64, "batch_size": 64})
    start.zero_mean_action(model)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], 0.0)


def test_a_residual_student_scores_the_set_points_it_applies(tmp_path):
    """DAgger under the wrapper: the teacher's actions become corrections, the objective
    scores u_base + scale mu, and the run evaluates through the wrapper."""
    from agents.learning import imitation, teachers
    from agents.learning.rl import make_vec_env

    venv = make_vec_env(2, 5, frame_stack=4, residual={"scale": 0.25, "base": "zone-adaptive"})
    resid = imitation.residual_of(venv)
    assert isinstance(resid, ResidualTuning)
    assert resid.base == "zone-adaptive"
    model = tiny_ppo(venv)
    start.zero_mean_action(model)
    teacher = teachers.OracleTeacher(venv.unwrapped)
    data = imitation.collect(model, venv, teacher, 3, 0.0, np.random.default_rng(0), {})
    # zero correction: the set-points applied are the base's, and u_prev is read from the
    # newest frame, before its extras
    np.testing.assert_allclose(data["u_prev"][2:], data["base"][:-2], atol=1e-6)
    # a teacher's set-points become the correction that applies them
    u = np.clip(resid._base + np.array([0.1, -0.05]), -1, 1)
    np.testing.assert_allclose(resid._base + 0.25 * resid.correction(u), u, atol=1e-12)
    out = tmp_path / "rs"
    conf = tmp_path / "rs.yml"
    hp = dict(TINY_PPO["servo_env/ServoTuning-v1"])
    hp["residual"] = "dict(scale=0.25, base='zone-adaptive')"
    hp["normalize"] = False
    hp["policy_kwargs"] = (
        hp["policy_kwargs"]
        .replace("SignalStats", "IdentifiedSignals")
        .replace("features_dim=32)", "features_dim=32, extras=6)")
    )
    conf.write_text(yaml.safe_dump({"servo_env/ServoTuning-v1": hp}))
    args = ["--conf-file", str(conf), "--out", str(out), "--rounds", "1"]
    assert imitation.main([*args, "--steps-per-round", "4", "--epochs", "1"]) == 0
    pol = LearnedPolicy.load(out / "model.zip")
    assert pol.checked.info.resolved.residual == {"scale": 0.25, "base": "zone-adaptive"}
    assert isinstance(pol.wrap(fresh(n=2)).venv, ResidualTuning)


def tiny_ppo(venv):
    from stable_baselines3 import PPO

    kw = {"n_steps": 64, "batch_size": 64}
    return PPO("MlpPolicy", venv, **kw)


def test_a_refined_base_keeps_the_meaning_of_the_correction():
    from agents.runs.hyperparams import same_correction

    mpc = {"scale": 0.1, "base": "zone-mpc", "input_fit": True, "load_ramp": True}
    valves = {**mpc, "base": "zone-mpc-valves"}
    assert same_correction(mpc, valves)  # zone-mpc-valves is zone-mpc at identified valves
    assert not same_correction(valves, mpc)  # the other way is not a refinement
    assert not same_correction(mpc, {**valves, "scale": 0.25})
    assert not same_correction({**mpc, "base": "zone-adaptive"}, valves)
    assert same_correction(None, None)
    assert not same_correction(None, mpc)
