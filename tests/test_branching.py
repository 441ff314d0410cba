"""servo_env.envs.branching: a copied environment's future is its source's, bit for bit."""

import numpy as np
import pytest

from servo_env.envs.branching import copy_envs, gather
from servo_env.envs.tracking.envs import ServoTrackingVectorEnv
from servo_env.envs.vector import ServoTuningVectorEnv

SEEDS = [11, 12, 13]
OPTIONS = {"sensors": "rig", "plant_spread": "rig"}


def _pair(cls, **kw):
    envs = [cls(3, autoreset_mode="Disabled", **OPTIONS, **kw) for _ in range(2)]
    for env in envs:
        env.reset(seed=SEEDS)
    return envs


@pytest.mark.parametrize("cls", [ServoTrackingVectorEnv, ServoTuningVectorEnv])
def test_a_gathered_env_runs_as_its_source(cls):
    rng = np.random.default_rng(0)
    a, b = _pair(cls)
    for _ in range(2):
        u = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        a.step(u)
        b.step(u)
    perm = np.array([2, 0, 1])
    gather(b.core, perm)
    for _ in range(4):
        u = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        oa, ra, *_ = a.step(u)
        ob, rb, *_ = b.step(u[perm])
        assert np.array_equal(ob, oa[perm])
        assert np.array_equal(rb, ra[perm])


def test_copies_draw_their_own_noise_from_the_same_state():
    env = ServoTrackingVectorEnv(2, autoreset_mode="Disabled", **OPTIONS)
    env.reset(seed=[5, 6])
    gather(env.core, np.array([0, 0]))
    assert env.core.noise_rngs[0] is not env.core.noise_rngs[1]
    obs, r, *_ = env.step(np.zeros((2, 2), np.float32))
    assert np.array_equal(obs[0], obs[1])
    assert r[0] == r[1]


def test_bad_indices_are_refused_and_change_nothing():
    env = ServoTrackingVectorEnv(2, autoreset_mode="Disabled", **OPTIONS)
    env.reset(seed=[5, 6])
    before = env.core.state.y.copy()
    with pytest.raises(ValueError, match="src_idx must be integers in \\[0, 1\\]"):
        gather(env.core, np.array([0, 2]))
    with pytest.raises(ValueError, match="src_idx must have 2 entries"):
        copy_envs(env.core, np.arange(2), env.core, np.array([0]))
    other = ServoTrackingVectorEnv(2, autoreset_mode="Disabled", sensors="ideal")
    other.reset(seed=[5, 6])
    with pytest.raises(ValueError, match="same type and configuration"):
        copy_envs(env.core, np.arange(2), other.core, np.arange(2))
    assert np.array_equal(env.core.state.y, before)
