"""ServoTuning-v1: API conventions, seeding, single/vector equivalence, bad input, reward."""

from __future__ import annotations

import json
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import random_actions, rollout, same

import servo_env
from servo_env.atlas import atlas as atlas_mod
from servo_env.atlas.atlas import random_points
from servo_env.atlas.grid import QUERY_ARGS
from servo_env.atlas.lookup import AtlasLookup
from servo_env.envs.config import EnvConfig
from servo_env.envs.interface import CMD_CENTRE, CMD_SCALE, OMEGA_H
from servo_env.envs.reward import GainSubjectToPeakReward, ZoneMarginReward
from servo_env.envs.single import ServoTuningEnv
from servo_env.envs.vector import ServoTuningVectorEnv
from servo_env.model.oil import params_at_temperature
from servo_env.model.packing import P_GAMMA, P_PR, P_X0
from servo_env.scenarios.file import load_scenarios, save_scenarios
from servo_env.scenarios.generators import FixedScenarios, RandomScenarios, nominal_scenarios
from servo_env.scenarios.scenario import Scenario

ATLAS_TOL_DB = atlas_mod.ATLAS_TOL_DB
COMPONENT_TOL_DB = atlas_mod.COMPONENT_TOL_DB


def make(atlas_path, **kw):
    return gym.make("servo_env/ServoTuning-v1", atlas=atlas_path, **kw)


# ----------------------------------------------------------------------------- conventions
def test_registered_with_time_limit_and_vector_entry_point(atlas_path):
    env = make(atlas_path)
    assert env.spec.id == "servo_env/ServoTuning-v1"
    assert env.spec.max_episode_steps == servo_env.MAX_EPISODE_STEPS == 200
    assert isinstance(env.unwrapped, ServoTuningEnv)
    venv = gym.make_vec("servo_env/ServoTuning-v1", num_envs=3, atlas=atlas_path)
    assert isinstance(venv.unwrapped, ServoTuningVectorEnv)
    assert venv.num_envs == 3
    assert venv.unwrapped.max_episode_steps == 200
    assert venv.observation_space.shape == (3, 66)


def test_gymnasium_check_env(atlas_path):
    from gymnasium.utils.env_checker import check_env

    for mode in (None, "rgb_array"):
        env = make(atlas_path, render_mode=mode).unwrapped  # with a spec: all render modes
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            check_env(env)
        assert not w, [str(x.message) for x in w]


def test_sb3_check_env(atlas_path):
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        check_env(ServoTuningEnv(atlas=atlas_path), warn=True)
    assert not w, [str(x.message) for x in w]


def test_spaces_and_docstring(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path)
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    assert env.observation_space.shape == (4 * 16 + 2,)
    assert env.observation_space.dtype == np.float32
    for section in (
        "## Description",
        "## Action Space",
        "## Observation Space",
        "## Rewards",
        "## Starting State",
        "## Episode End",
        "## Arguments",
        "## Version History",
    ):
        assert section in ServoTuningEnv.__doc__
    assert ServoTuningEnv(
        atlas=atlas_path, observe_temperature=True, n_samples=4
    ).observation_space.shape == (4 * 4 + 3,)


# ----------------------------------------------------------------------------- seeding
def test_same_seed_same_episode_bit_for_bit(atlas_path):
    acts = random_actions(40, seed=1, lo=-1.2, hi=1.2)
    a = rollout(ServoTuningEnv(atlas=atlas_path, sensors="rig"), acts, seed=7)
    b = rollout(ServoTuningEnv(atlas=atlas_path, sensors="rig"), acts, seed=7)
    for x, y in zip(a, b, strict=True):
        assert same(x[0], y[0])
        assert x[1] == y[1]
        assert x[4] == y[4]
    c = rollout(ServoTuningEnv(atlas=atlas_path, sensors="rig"), acts, seed=8)
    assert not same(a[5][0], c[5][0])


def test_reset_without_seed_continues_the_stream(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path)
    o1, _ = env.reset(seed=3)
    o2, _ = env.reset()
    env.reset(seed=3)
    o3, _ = env.reset()
    assert same(o2, o3)
    assert not same(o1, o2)


# ----------------------------------------------------------------------------- single == vector
def test_vector_env_equals_sync_vector_env_of_single_envs(atlas_path):
    n, horizon = 4, 6
    kw = dict(atlas=atlas_path, max_episode_steps=horizon)
    sync = gym.make_vec(
        "servo_env/ServoTuning-v1", num_envs=n, vectorization_mode="sync", horizon=horizon, **kw
    )
    nat = gym.make_vec("servo_env/ServoTuning-v1", num_envs=n, **kw)
    assert isinstance(nat.unwrapped, ServoTuningVectorEnv)
    o1, i1 = sync.reset(seed=11)
    o2, i2 = nat.reset(seed=11)
    assert same(o1, o2)
    assert same(i1["zone_margin_db"], i2["zone_margin_db"])
    acts = random_actions(3 * horizon + 3, seed=2, shape=(n, 2), lo=-1.3, hi=1.3)
    for a in acts:
        r1, r2 = sync.step(a), nat.step(a)
        for j in range(4):
            assert same(r1[j], r2[j]), j
        for key in (
            "zone_margin_db",
            "gain_advantage_db",
            "in_zone",
            "action_clipped",
            "n_clipped",
            "step",
        ):
            assert same(r1[4][key], r2[4][key]), key
        assert same(r1[4]["condition"]["temperature"], r2[4]["condition"]["temperature"])
        assert same(r1[4]["tuning"]["x0"], r2[4]["tuning"]["x0"])


def test_same_step_autoreset_equals_sync(atlas_path):
    n, horizon = 3, 4
    sync = gym.vector.SyncVectorEnv(
        [
            lambda: gym.make(
                "servo_env/ServoTuning-v1",
                atlas=atlas_path,
                max_episode_steps=horizon,
                horizon=horizon,
            )
        ]
        * n,
        autoreset_mode="SameStep",
    )
    nat = ServoTuningVectorEnv(
        n, max_episode_steps=horizon, autoreset_mode="SameStep", atlas=atlas_path
    )
    assert same(sync.reset(seed=4)[0], nat.reset(seed=4)[0])
    for a in random_actions(2 * horizon + 1, seed=3, shape=(n, 2)):
        r1, r2 = sync.step(a), nat.step(a)
        for j in range(4):
            assert same(r1[j], r2[j])
        if r1[3].any():
            for b in np.flatnonzero(r1[3]):
                assert same(r1[4]["final_obs"][b], r2[4]["final_obs"][b])
            assert same(
                r1[4]["final_info"]["zone_margin_db"][r1[3]],
                r2[4]["final_info"]["zone_margin_db"][r1[3]],
            )


def test_sb3_vec_env_equals_dummy_vec_env(atlas_path):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from servo_env.envs.sb3 import ServoTuningVecEnv

    n, horizon = 3, 5
    dummy = DummyVecEnv(
        [
            lambda: gym.make(
                "servo_env/ServoTuning-v1",
                atlas=atlas_path,
                max_episode_steps=horizon,
                horizon=horizon,
            )
        ]
        * n
    )
    nat = ServoTuningVecEnv(n, max_episode_steps=horizon, atlas=atlas_path)
    dummy.seed(21)
    nat.seed(21)
    assert same(dummy.reset(), nat.reset())
    saw_end = False
    for a in random_actions(2 * horizon + 2, seed=5, shape=(n, 2)):
        o1, r1, d1, i1 = dummy.step(a)
        o2, r2, d2, i2 = nat.step(a)
        assert same(o1, o2)
        assert same(r1, r2)
        assert same(d1, d2)
        assert r2.dtype == np.float32
        for x, y in zip(i1, i2, strict=True):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            assert ("terminal_observation" in x) == ("terminal_observation" in y)
            if "terminal_observation" in x:
                saw_end = True
                assert same(x["terminal_observation"], y["terminal_observation"])
                assert y["TimeLimit.truncated"] is True
            assert x["zone_margin_db"] == y["zone_margin_db"]
    assert saw_end


def test_sb3_ppo_trains_on_native_vec_env(atlas_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from servo_env import ServoTuningVecEnv

    venv = VecMonitor(ServoTuningVecEnv(8, max_episode_steps=16, atlas=atlas_path))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert len(model.ep_info_buffer) > 0


# ----------------------------------------------------------------------------- bad input
def _snapshot(core):
    return (
        core.state.y.copy(),
        core.state.t.copy(),
        core.state.aux.copy(),
        core.u.copy(),
        core.x0.copy(),
        core.pr.copy(),
        core.k.copy(),
        core.obs.copy(),
        [r.bit_generator.state for r in core.rngs],
    )


def _assert_same_snapshot(before, after):
    for x, y in zip(before, after, strict=True):
        if isinstance(x, list):  # generator states
            assert x == y
        else:
            assert same(x, y)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises_and_changes_nothing(atlas_path, bad):
    env = ServoTuningEnv(atlas=atlas_path, sensors="rig")
    ref = ServoTuningEnv(atlas=atlas_path, sensors="rig")
    env.reset(seed=1)
    ref.reset(seed=1)
    acts = random_actions(6, seed=9)
    for a in acts[:3]:
        env.step(a)
        ref.step(a)
    before = _snapshot(env._core)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.1, bad]))
    _assert_same_snapshot(before, _snapshot(env._core))
    for a in acts[3:]:
        r1, r2 = env.step(a), ref.step(a)
        assert same(r1[0], r2[0])
        assert r1[1] == r2[1]


def test_vector_non_finite_action_raises_and_changes_nothing(atlas_path):
    v = ServoTuningVectorEnv(4, atlas=atlas_path)
    v.reset(seed=0)
    v.step(np.zeros((4, 2)))
    before = _snapshot(v.core)
    a = np.zeros((4, 2))
    a[2, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        v.step(a)
    _assert_same_snapshot(before, _snapshot(v.core))


def test_out_of_range_actions_clipped_and_counted(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([3.0, -2.0]))
    assert info["action_clipped"] == 2
    assert info["n_clipped"] == 2
    assert info["tuning"]["x0"] == pytest.approx(1.5)
    assert info["tuning"]["p_r"] == 0.0
    _, _, _, _, info = env.step(np.array([0.5, 1.0 + 1e-3]))
    assert info["action_clipped"] == 1
    assert info["n_clipped"] == 3
    _, _, _, _, info = env.step(np.array([0.5, 0.5]))
    assert info["action_clipped"] == 0
    assert info["n_clipped"] == 3
    env.reset()
    _, _, _, _, info = env.step(np.array([0.0, 0.0]))
    assert info["n_clipped"] == 0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"control_interval": 0.0}, "control_interval"),
        ({"control_interval": 2.0}, "control_interval"),
        ({"n_samples": 0}, "n_samples"),
        ({"n_samples": 2.5}, "n_samples"),
        ({"horizon": 0}, "horizon"),
        ({"relief_sag": 0.7}, "relief_sag"),
        ({"dcv_delay": -0.001}, "dcv_delay"),
        ({"rate_limits": (0.0, 1.0)}, "rate_limits"),
        ({"rate_limits": "fast"}, "rate_limits"),
        ({"x0_range": (0.01, 1.5)}, "x0_range"),
        ({"x0_range": (1.0, 0.5)}, "x0_range"),
        ({"p_r_range": (0.0, 0.9)}, "p_r_range"),
        ({"initial_tuning": (5.0, 0.1)}, "initial_tuning"),
        ({"initial_tuning": "best"}, "initial_tuning"),
        ({"reward": "speed"}, "reward"),
        ({"sensors": "perfect"}, "sensors"),
        ({"sensors": {"ripple": 2.0}}, "sensors.ripple"),
        ({"scenarios": "chaos"}, "scenarios"),
        ({"scenarios": RandomScenarios(t_l=(0.0, 0.5))}, "t_l"),
        ({"waveform": "triangle"}, "waveform"),
        ({"frequency": -1.0}, "w"),
        ({"observe_temperature": "yes"}, "observe_temperature"),
        ({"num_threads": 0}, "num_threads"),
        ({"rtol": 0.5}, "rtol"),
        ({"render_mode": "video"}, "render_mode"),
        ({"speed": 3}, "unknown argument"),
    ],
)
def test_invalid_constructor_argument_names_itself(atlas_path, kwargs, name):
    with pytest.raises(ValueError, match=name):
        ServoTuningEnv(atlas=atlas_path, **kwargs)


def test_invalid_vector_arguments(atlas_path):
    with pytest.raises(ValueError, match="num_envs"):
        ServoTuningVectorEnv(0, atlas=atlas_path)
    with pytest.raises(ValueError, match="max_episode_steps"):
        ServoTuningVectorEnv(2, max_episode_steps=0, atlas=atlas_path)
    with pytest.raises(ValueError, match="autoreset_mode"):
        ServoTuningVectorEnv(2, autoreset_mode="sometimes", atlas=atlas_path)
    with pytest.raises(ValueError, match="atlas"):
        ServoTuningEnv(atlas="/nonexistent/atlas.npz")


# ----------------------------------------------------------------------------- info, limits
def test_info_every_step(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path, relief_sag=0.06)
    _, info = env.reset(seed=2)
    keys = {
        "in_zone",
        "gain_advantage_db",
        "peak_margin_db",
        "zone_margin_db",
        "condition",
        "tuning",
        "travel",
        "action_clipped",
        "n_clipped",
        "time",
        "step",
    }
    assert keys <= set(info)
    b = env._core.generator.bounds()
    for k, a in enumerate(random_actions(10, seed=4)):
        _, _r, term, trunc, info = env.step(a)
        assert keys <= set(info)
        assert not term
        assert not trunc
        c, t = info["condition"], info["tuning"]
        for ch in ("v_off", "v_amp", "t_l", "temperature"):
            assert b[ch][0] - 1e-12 <= c[ch] <= b[ch][1] + 1e-12
        assert info["zone_margin_db"] == min(info["gain_advantage_db"], info["peak_margin_db"])
        assert info["in_zone"] == (info["zone_margin_db"] >= 0)
        assert t["x0"] == pytest.approx(0.05 * 30 ** ((a[0] + 1) / 2), rel=1e-6)
        assert t["p_r"] == pytest.approx(0.25 * (a[1] + 1), abs=1e-7)
        assert t["p_r_effective"] == pytest.approx(0.94 * t["p_r"], rel=1e-12)
        assert info["step"] == k + 1
        assert info["time"] == pytest.approx(0.1 * (k + 1))


def test_truncation_at_the_limit_and_never_termination(atlas_path):
    env = make(atlas_path, max_episode_steps=5, horizon=5)
    env.reset(seed=0)
    for k in range(5):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        assert not term
        assert trunc == (k == 4)
    v = ServoTuningVectorEnv(2, max_episode_steps=5, atlas=atlas_path)
    v.reset(seed=0)
    for k in range(5):
        _, _, term, trunc, _ = v.step(np.zeros((2, 2)))
        assert not term.any()
        assert trunc.all() == (k == 4)
    _, r, term, trunc, info = v.step(np.zeros((2, 2)))  # NextStep: the reset step
    assert not trunc.any()
    assert np.all(r == 0.0)
    assert np.all(info["step"] == 0)


def test_running_past_the_horizon_holds_the_condition(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path, horizon=3)
    env.reset(seed=5)
    with pytest.warns(UserWarning, match="horizon"):
        infos = [env.step(np.zeros(2))[4] for _ in range(6)]
    assert infos[-1]["condition"] == infos[-2]["condition"]


def test_vector_reset_mask_and_disabled_autoreset(atlas_path):
    v = ServoTuningVectorEnv(3, max_episode_steps=2, autoreset_mode="Disabled", atlas=atlas_path)
    v.reset(seed=1)
    v.step(np.zeros((3, 2)))
    v.step(np.zeros((3, 2)))
    with pytest.raises(RuntimeError, match="reset_mask"):
        v.step(np.zeros((3, 2)))
    _obs, info = v.reset(options={"reset_mask": np.array([True, True, True])})
    assert np.all(info["step"] == 0)
    assert info["_step"].all()
    v.step(np.zeros((3, 2)))


def test_render_rgb_array(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path, render_mode="rgb_array")
    env.reset(seed=0)
    for a in random_actions(4, seed=0):
        env.step(a)
    img = env.render()
    assert isinstance(img, np.ndarray)
    assert img.dtype == np.uint8
    assert img.ndim == 3
    assert img.shape[2] == 3
    assert img.shape[0] > 100
    assert img.std() > 5
    env.close()


# ----------------------------------------------------------------------------- scenarios
def test_scenario_set_round_trip_and_fixed_replay(atlas_path, tmp_path):
    gen = RandomScenarios(waveform=("sine", "square", "two_step"))
    scs = gen.sample_many(5, seed=3, duration=20.0, dt=0.1)
    assert scs == gen.sample_many(5, seed=3, duration=20.0, dt=0.1)
    path = tmp_path / "held_out.json"
    save_scenarios(path, scs, meta={"purpose": "test"})
    assert json.loads(path.read_text())["meta"] == {"purpose": "test"}
    back = load_scenarios(path)
    assert back == scs
    env = ServoTuningEnv(atlas=atlas_path, scenarios=str(path))
    assert isinstance(env._core.generator, FixedScenarios)
    o1, _ = env.reset(seed=0, options={"scenario": 2})
    assert env.scenario == scs[2]
    other = ServoTuningEnv(atlas=atlas_path)
    o2, _ = other.reset(seed=0, options={"scenario": scs[2]})
    assert same(o1, o2)
    for a in random_actions(5):
        assert same(env.step(a)[0], other.step(a)[0])


def test_scenario_generators(atlas):
    rng = np.random.default_rng(0)
    gen = RandomScenarios()
    for _ in range(50):
        sc = gen.sample(rng, 20.0, 0.1)
        env = sc.envelope()
        assert 0.10 <= env["v_off"][0] <= env["v_off"][1] <= 0.30
        assert 0.05 - 1e-12 <= env["v_amp"][0] <= env["v_amp"][1] <= 0.15
        assert 30.0 <= env["temperature"][0] <= env["temperature"][1] <= 60.0
        t = np.linspace(0, 20, 2001)
        v = sc.values(t)
        assert np.all(v["v_amp"] <= 0.8 * v["v_off"] + 1e-12)  # the command never crosses 0
        assert np.allclose(np.array(sc.times) / 0.1, np.round(np.array(sc.times) / 0.1))
        assert 0.2 <= sc.w <= 1.0
    nom = nominal_scenarios().sample(rng, 20.0, 0.1)
    assert set(nom.temp_values) == {45.0}
    with pytest.raises(ValueError, match="v_amp"):
        Scenario.constant(v_amp=-0.1)
    with pytest.raises(ValueError, match="times"):
        Scenario(
            duration=5,
            times=(0.0, 6.0),
            v_off=(0.1, 0.1),
            v_off_rate=(0, 0),
            v_amp=(0.1, 0.1),
            v_amp_rate=(0, 0),
            t_l=(0, 0),
            t_l_rate=(0, 0),
            temp_times=(0,),
            temp_values=(45,),
        )


def test_ramps_and_temperature_drive_the_plant(atlas_path):
    sc = Scenario(
        duration=2.0,
        times=(0.0, 1.0),
        v_off=(0.15, 0.25),
        v_off_rate=(0.0, -0.05),
        v_amp=(0.1, 0.1),
        v_amp_rate=(0.0, 0.02),
        t_l=(0.058, 0.1),
        t_l_rate=(0.0, 0.0),
        temp_times=(0.0, 2.0),
        temp_values=(35.0, 55.0),
        w=0.5,
        phase=0.3,
    )
    env = ServoTuningEnv(atlas=atlas_path, horizon=20)
    obs, _ = env.reset(seed=0, options={"scenario": sc})
    core = env._core
    m = core.m
    for k in range(20):
        t_start = k * 0.1
        obs, _, _, _, info = env.step(np.zeros(2))
        tm = t_start + 0.05
        assert info["condition"]["v_off"] == pytest.approx(
            0.15 if tm < 1 else 0.25 - 0.05 * (tm - 1)
        )
        assert info["condition"]["temperature"] == pytest.approx(35 + 10 * tm)
        gamma = params_at_temperature(info["condition"]["temperature"]).gamma
        assert core.prm[0, P_GAMMA] == pytest.approx(gamma, rel=1e-12)
        # the command channel is the command itself, at the sample times
        ts = t_start + np.arange(1, m + 1) * 0.1 / m
        if t_start >= 1.0 - 1e-9:  # second segment: ramps
            off, amp = 0.25 - 0.05 * (ts - 1.0), 0.1 + 0.02 * (ts - 1.0)
        else:
            off, amp = np.full(m, 0.15), np.full(m, 0.1)
        cmd = off + amp * np.sin(0.5 * OMEGA_H * ts + 0.3)
        assert np.allclose(obs[3 * m : 4 * m], (cmd - CMD_CENTRE) / CMD_SCALE, atol=1e-5)


def test_two_step_and_square_inputs(atlas_path):
    sc = Scenario.constant(0.2, 0.1, waveform="two_step", hold=0.3, phase=0.0, duration=2.0)
    env = ServoTuningEnv(atlas=atlas_path, horizon=20)
    env.reset(seed=0, options={"scenario": sc})
    m = env._core.m
    levels = []
    for _ in range(12):
        obs = env.step(np.zeros(2))[0]
        cmd = obs[3 * m : 4 * m] * CMD_SCALE + CMD_CENTRE
        assert np.ptp(cmd) < 1e-6  # constant within an interval
        levels.append(round(float(cmd[0]), 4))
    assert levels == [0.3] * 3 + [0.1] * 3 + [0.3] * 3 + [0.1] * 3
    env2 = ServoTuningEnv(atlas=atlas_path, waveform="square", frequency=0.4)
    env2.reset(seed=1)
    assert env2.scenario.waveform == "square"
    assert env2.scenario.w == 0.4
    env2.reset(seed=1, options={"scenario": Scenario.constant(0.2, 0.1, waveform="square", w=0.4)})
    cmd = np.concatenate([env2.step(np.zeros(2))[0][3 * m : 4 * m] for _ in range(4)])
    assert set(np.round(cmd.astype(float) * CMD_SCALE + CMD_CENTRE, 5).tolist()) == {0.1, 0.3}


def test_sensor_noise_and_ripple(atlas_path):
    acts = random_actions(5, seed=3)
    ideal = rollout(ServoTuningEnv(atlas=atlas_path), acts, seed=4)
    rig = rollout(ServoTuningEnv(atlas=atlas_path, sensors="rig"), acts, seed=4)
    ripple = rollout(ServoTuningEnv(atlas=atlas_path, sensors={"ripple": 0.05}), acts, seed=4)
    m = 16
    for a, b, c in zip(ideal[1:], rig[1:], ripple[1:], strict=True):
        assert not same(a[0][: 3 * m], b[0][: 3 * m])
        assert same(a[0][3 * m :], b[0][3 * m :])  # command and set-points are exact
        assert a[1] == b[1]  # the reward never sees the noise
        assert same(a[0][m : 3 * m], c[0][m : 3 * m])  # ripple touches only the speed
        phi, phi_r = a[0][:m] * 0.25 + 0.25, c[0][:m] * 0.25 + 0.25
        rel = phi_r / phi - 1
        assert np.abs(rel).max() <= 0.05 + 1e-5
        assert np.abs(rel).max() > 0.005


def test_rate_limits(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path, rate_limits=(0.5, 0.25), initial_tuning="nominal")
    _, info = env.reset(seed=0)
    x0, pr = info["tuning"]["x0"], info["tuning"]["p_r"]
    assert (x0, pr) == pytest.approx((0.379, 0.1))
    for a in [np.array([1.0, 1.0])] * 5 + [np.array([-1.0, -1.0])] * 5:
        _obs, _r, _, _, info = env.step(a)
        assert abs(info["tuning"]["x0"] - x0) <= 0.05 + 1e-12
        assert abs(info["tuning"]["p_r"] - pr) <= 0.025 + 1e-12
        x0, pr = info["tuning"]["x0"], info["tuning"]["p_r"]
    assert pr == pytest.approx(0.1)


# ----------------------------------------------------------------------------- reward
def test_lookup_reproduces_atlas_query(atlas):
    lk = AtlasLookup(atlas)
    assert lk.fast
    p = random_points(atlas, 3000, np.random.default_rng(5))
    p["x0"][:20] = 3.0  # outside: both clip onto the grid
    p["p_r"][20:40] = -0.2
    p["temperature"][40:60] = 80.0
    q = atlas.query(**p)
    ab = lk(*[p[k] for k in QUERY_ARGS])
    assert np.abs(ab[:, 0] - q["gain_advantage"]).max() < 1e-9
    assert np.abs(ab[:, 1] - q["peak_margin"]).max() < 1e-9
    with pytest.raises(ValueError, match="finite"):
        lk(*[np.array([np.nan])] * 6)


def test_reward_formulas(atlas_path):
    acts = random_actions(30, seed=8, lo=-1.3, hi=1.3)
    for rew in (
        ZoneMarginReward(),
        GainSubjectToPeakReward(),
        ZoneMarginReward((-2, 0.1), 1.0),
        GainSubjectToPeakReward((-3, 3), peak_weight=2.0, travel_weight=0.5),
    ):
        env = ServoTuningEnv(atlas=atlas_path, reward=rew)
        _, info = env.reset(seed=9)
        u_prev = np.array(
            [
                2 * math.log(info["tuning"]["x0"] / 0.05) / math.log(30) - 1,
                4 * info["tuning"]["p_r"] - 1,
            ]
        )
        lo, hi = rew.reward_range
        for a in acts:
            _, r, _, _, info = env.step(a)
            u = np.clip(a.astype(float), -1, 1)
            travel = 0.5 * np.abs(u - u_prev).sum()
            assert info["travel"] == pytest.approx(travel, abs=1e-12)
            A, B = info["gain_advantage_db"], info["peak_margin_db"]
            if isinstance(rew, ZoneMarginReward):
                raw = min(A, B)
            else:
                raw = A if B >= 0 else rew.peak_weight * B
            expect = min(max(raw, rew.clip[0]), rew.clip[1]) - rew.travel_weight * travel
            assert r == pytest.approx(expect, abs=1e-12)
            assert lo <= r <= hi
            u_prev = u


def test_reward_uses_the_sagged_relief_setting(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path, relief_sag=0.06)
    env.reset(seed=3)
    _, _, _, _, info = env.step(np.array([0.2, 0.4]))
    core = env._core
    assert core.prm[0, P_PR] == pytest.approx(0.94 * info["tuning"]["p_r"])
    c = info["condition"]
    q = core.atlas.query(
        core.prm[0, P_X0], core.prm[0, P_PR], c["v_off"], c["v_amp"], c["t_l"], c["temperature"]
    )
    assert info["zone_margin_db"] == pytest.approx(float(q["margin"]), abs=1e-9)


@pytest.mark.slow
def test_reward_matches_direct_frequency_response(atlas):
    """|atlas margin - direct| <= ATLAS_TOL_DB at random env steps; components COMPONENT_TOL_DB."""
    from servo_env.atlas.atlas import default_path
    from servo_env.atlas.verify import direct

    if not default_path().exists():
        pytest.skip("the shipped atlas servo_env/data/atlas.npz is not built yet")
    env = ServoTuningEnv(relief_sag=0.06)
    rng = np.random.default_rng(12)
    pts = {k: [] for k in QUERY_ARGS}
    got = {k: [] for k in ("gain_advantage_db", "peak_margin_db", "zone_margin_db")}
    for ep in range(4):
        env.reset(seed=100 + ep)
        for k in range(60):
            _, _, _, _, info = env.step(rng.uniform(-1, 1, 2))
            if k % 10 == 9:
                c, t = info["condition"], info["tuning"]
                for key in ("v_off", "v_amp", "t_l", "temperature"):
                    pts[key].append(c[key])
                pts["x0"].append(t["x0"])
                pts["p_r"].append(t["p_r_effective"])
                for key in got:
                    got[key].append(info[key])
    pts = {k: np.array(v) for k, v in pts.items()}
    d = direct(env.atlas, pts)
    for key, dkey in (
        ("gain_advantage_db", "gain_advantage"),
        ("peak_margin_db", "peak_margin"),
        ("zone_margin_db", "margin"),
    ):
        err = np.abs(np.array(got[key]) - d[dkey])
        tol = ATLAS_TOL_DB if key == "zone_margin_db" else COMPONENT_TOL_DB
        assert err.max() <= tol, (key, err.max(), tol)


def test_config_names_cover_the_docstring():
    for name in EnvConfig.names():
        assert name in EnvConfig.__doc__
        assert name in ServoTuningEnv.__doc__


def test_reset_options(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path)
    _, info = env.reset(seed=0, options={"initial_tuning": (0.5, 0.2)})
    assert (info["tuning"]["x0"], info["tuning"]["p_r"]) == pytest.approx((0.5, 0.2))
    _, info = env.reset(seed=0, options={"initial_tuning": "nominal"})
    assert info["tuning"]["x0"] == pytest.approx(0.379)
    with pytest.raises(ValueError, match="initial_tuning"):
        env.reset(options={"initial_tuning": (9.0, 0.2)})
    with pytest.raises(ValueError, match="fixed scenario set"):
        env.reset(options={"scenario": 0})
    with pytest.raises(ValueError, match="outside the atlas"):
        env.reset(options={"scenario": Scenario.constant(v_off=0.5)})
    v = ServoTuningVectorEnv(2, atlas=atlas_path)
    sc = [Scenario.constant(0.15, 0.1), Scenario.constant(0.25, 0.12)]
    _, info = v.reset(seed=0, options={"scenario": sc})
    assert np.allclose(info["condition"]["v_off"], [0.15, 0.25])


def test_invalid_reset_option_changes_nothing(atlas_path):
    v = ServoTuningVectorEnv(3, atlas=atlas_path)
    v.reset(seed=0)
    v.step(np.zeros((3, 2)))
    before = _snapshot(v.core)
    bad = [Scenario.constant(), Scenario.constant(), Scenario.constant(t_l=0.5)]
    with pytest.raises(ValueError, match="t_l"):
        v.reset(options={"scenario": bad})
    _assert_same_snapshot(before, _snapshot(v.core))


def test_integration_error_propagates_and_changes_nothing(atlas_path, monkeypatch):
    import servo_env.envs.core as te  # where the core calls the plant
    from servo_env.model.integrator import IntegrationError

    env = ServoTuningEnv(atlas=atlas_path)
    env.reset(seed=0)
    env.step(np.array([0.3, -0.2]))
    before = _snapshot(env._core)

    def failing(*args, **kwargs):
        raise IntegrationError("integration failed for plants [0]; state unchanged")

    monkeypatch.setattr(te, "simulate", failing)
    with pytest.raises(IntegrationError):
        env.step(np.array([-0.9, 0.9]))
    _assert_same_snapshot(before, _snapshot(env._core))


def test_an_environment_does_not_depend_on_its_batch(atlas_path):
    """Env 1 of a batch whose env 0 starts in the null region equals env 1 alone."""
    null = Scenario.constant(0.10, 0.07, waveform="two_step", hold=0.3)  # trough at i = 0.03
    normal = Scenario.constant(0.2, 0.1)
    pair = ServoTuningVectorEnv(2, atlas=atlas_path, initial_tuning="nominal")
    solo = ServoTuningVectorEnv(1, atlas=atlas_path, initial_tuning="nominal")
    o2, _ = pair.reset(seed=0, options={"scenario": [null, normal]})
    o1, _ = solo.reset(seed=1, options={"scenario": [normal]})
    assert same(o2[1], o1[0])
    for a in random_actions(5, seed=0, shape=(2, 2)):
        assert same(pair.step(a)[0][1], solo.step(a[1:])[0][0])


def test_sb3_vec_env_takes_one_seed_per_env():
    """``seed([s0, s1, ...])`` seeds env ``i`` with ``s_i``: env 2 of seeds (7, 8, 7) runs
    env 0's episode; a list of the wrong length, or a negative seed, is refused by name."""
    from servo_env.envs.sb3 import ServoTuningVecEnv

    venv = ServoTuningVecEnv(num_envs=3)
    venv.seed([7, 8, 7])
    obs = venv.reset()
    np.testing.assert_array_equal(obs[0], obs[2])
    assert not np.array_equal(obs[0], obs[1])
    with pytest.raises(ValueError, match=r"one per environment \(3\); got 2"):
        venv.seed([1, 2])
    with pytest.raises(ValueError, match="seed must be None or an integer >= 0"):
        venv.seed([1, -2, 3])
