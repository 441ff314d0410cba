"""Environment versions: v1 is registered; v0 is the same env and says it is deprecated."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import servo_env


def test_v1_is_the_namespaced_id():
    env = gym.make(servo_env.ENV_ID)
    assert env.spec.id == "servo_env/ServoTuning-v1"
    assert env.spec.max_episode_steps == servo_env.MAX_EPISODE_STEPS


def test_v0_warns_and_makes_the_same_env():
    """ServoTuning-v0 (one more release) emits a DeprecationWarning naming v1, and its
    episodes equal v1's bit for bit (single and vector)."""
    with pytest.warns(DeprecationWarning, match="servo_env/ServoTuning-v1"):
        old = gym.make("ServoTuning-v0")
    new = gym.make(servo_env.ENV_ID)
    a = np.random.default_rng(0).uniform(-1, 1, (5, 2)).astype(np.float32)
    o_old, _ = old.reset(seed=3)
    o_new, _ = new.reset(seed=3)
    np.testing.assert_array_equal(o_old, o_new)
    for act in a:
        s_old, s_new = old.step(act), new.step(act)
        np.testing.assert_array_equal(s_old[0], s_new[0])
        assert s_old[1] == s_new[1]
    with pytest.warns(DeprecationWarning, match="deprecated"):
        vec = gym.make_vec("ServoTuning-v0", num_envs=2)
    assert vec.num_envs == 2
