"""servo_env/ServoTracking-v0: the contract of ServoTuning, a closed loop, a measured reward."""

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import random_actions, rollout, same

import servo_env  # noqa: F401  (registers the ids)
from servo_env.envs.tracking.config import TrackingConfig
from servo_env.envs.tracking.envs import (
    ServoTrackingEnv,
    ServoTrackingVecEnv,
    ServoTrackingVectorEnv,
)
from servo_env.envs.tracking.reward import TrackingReward
from servo_env.model.packing import P_EPS_INV

ID = "servo_env/ServoTracking-v0"


def test_registered_with_time_limit_vector_entry_point_and_closed_loop():
    env = gym.make(ID)
    assert env.spec.max_episode_steps == 200
    assert isinstance(env.unwrapped, ServoTrackingEnv)
    assert np.all(env.unwrapped._core.prm[:, P_EPS_INV] == 1.0)
    venv = gym.make_vec(ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, ServoTrackingVectorEnv)
    # A sibling of the tuning core, not a tuning core with its atlas nulled.
    core = env.unwrapped._core
    assert not hasattr(core, "atlas")
    assert not hasattr(core, "lookup")
    assert not hasattr(env.unwrapped.interface, "atlas")
    assert isinstance(env.unwrapped.interface.reward, TrackingReward)
    assert not hasattr(env.unwrapped, "atlas")


def test_both_checkers_pass():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check

    check_env(gym.make(ID).unwrapped)
    sb3_check(ServoTrackingEnv(), warn=True)


def test_reward_is_the_measured_integral_error_and_needs_no_atlas():
    env = ServoTrackingEnv(sensors="rig")
    env.reset(seed=5)
    core = env._core
    for a in random_actions(5, seed=1):
        _, r, _, _, info = env.step(a)
        # Recomputed from what the rig logs: command and tachometer samples.
        err = core.cmd - core.readings[:, :, 0]
        want = -np.abs(err).mean() / 0.01 - 0.1 * info["travel"]
        assert r == pytest.approx(want, rel=1e-12)
        assert info["tracking_error"] == pytest.approx(np.abs(err).mean() / 0.01)
        # The rig's sensors make the measured error differ from the true one.
        assert info["tracking_error"] != info["tracking_error_true"]
    with pytest.raises(ValueError, match="atlas must be None"):
        ServoTrackingEnv(atlas="servo_env/data/atlas.npz")


def test_ideal_sensors_measure_the_true_error():
    env = ServoTrackingEnv()
    env.reset(seed=2)
    for a in random_actions(4, seed=3):
        info = env.step(a)[4]
        assert info["tracking_error"] == info["tracking_error_true"]


def test_tuning_matters_a_starved_orifice_tracks_worse():
    # x0 at the range's floor throttles the return line: the speed cannot follow.
    def mean_error(x0):
        env = ServoTrackingEnv(initial_tuning=(x0, 0.1))
        env.reset(seed=9)
        u = env.interface.actions.action(x0, 0.1)
        return np.mean([env.step(u)[4]["tracking_error"] for _ in range(30)])

    assert mean_error(0.05) > 3 * mean_error(0.5)


def test_same_seed_same_episode_and_vector_equals_sync():
    acts = random_actions(20, seed=4, lo=-1.2, hi=1.2)
    a = rollout(ServoTrackingEnv(sensors="rig"), acts, seed=7)
    b = rollout(ServoTrackingEnv(sensors="rig"), acts, seed=7)
    for x, y in zip(a, b, strict=True):
        assert same(x[0], y[0])
        assert x[1] == y[1]
    n, horizon = 3, 5
    sync = gym.make_vec(
        ID, num_envs=n, vectorization_mode="sync", horizon=horizon, max_episode_steps=horizon
    )
    nat = gym.make_vec(ID, num_envs=n, max_episode_steps=horizon)
    assert same(sync.reset(seed=11)[0], nat.reset(seed=11)[0])
    for a in random_actions(2 * horizon + 1, seed=2, shape=(n, 2)):
        r1, r2 = sync.step(a), nat.step(a)
        for j in range(4):
            assert same(r1[j], r2[j]), j
        assert same(r1[4]["tracking_error"], r2[4]["tracking_error"])


def test_sb3_vec_env_steps_and_truncates():
    venv = ServoTrackingVecEnv(4, max_episode_steps=3)
    venv.seed(1)
    venv.reset()
    for _ in range(3):
        _, r, d, infos = venv.step(np.zeros((4, 2), np.float32))
    assert d.all()
    assert all(i["TimeLimit.truncated"] for i in infos)
    assert np.isfinite(r).all()


def test_bad_action_raises_and_changes_nothing():
    env = ServoTrackingEnv()
    env.reset(seed=1)
    env.step(np.zeros(2, np.float32))
    y = env._core.state.y.copy()
    for bad in (np.array([np.nan, 0.0]), np.zeros(3)):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    assert same(env._core.state.y, y)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"eps": 0.0}, "eps"),
        ({"eps": True}, "eps"),
        ({"reward": "zone_margin"}, "reward"),
        ({"error_scale": 0.0}, "error_scale"),
        ({"travel_weight": -1.0}, "travel_weight"),
    ],
)
def test_invalid_tracking_options_name_themselves(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TrackingConfig(**kwargs)


def test_ise_reward():
    rw = TrackingReward("ise", error_scale=0.1, travel_weight=0.0)
    e = np.array([[0.1, -0.1, 0.0, 0.2]])
    assert rw(e, np.zeros(1))[0] == pytest.approx(-np.mean(e**2) / 0.01)


def test_reset_takes_a_scenario_option_with_no_atlas_to_check_it_against():
    """The nulled atlas of the old subclassed core made this an AttributeError."""
    env = ServoTrackingEnv()
    env.reset(seed=1)
    sc = env.scenario
    env.reset(seed=2, options={"scenario": sc})
    assert env.scenario is sc
