"""Calls the env refuses leave everything as it was; an env does not depend on its batch.

Issue 21, items 4-6: a refused ``reset`` through ``gym.make`` must not restart the time
limit (Gymnasium's ``TimeLimit`` zeroes its count first; the env counts its own); a
masked array must not pass the finiteness check; with the vacuum floor on, an
environment's trajectory must be the same alone as in a batch.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import random_actions

import servo_env  # noqa: F401  (registers the ids)
from servo_env import ENV_ID, LEGACY_ENV_ID, MAX_EPISODE_STEPS
from servo_env.envs.sb3 import ServoTuningVecEnv
from servo_env.envs.single import ServoTuningEnv
from servo_env.envs.vector import ServoTuningVectorEnv

# --- 4. a refused reset through gym.make --------------------------------------------


def _truncation_step(env, refuse_at: int | None, bad: dict) -> int | None:
    env.reset(seed=0)
    for k in range(1, 2 * MAX_EPISODE_STEPS):
        if k == refuse_at:
            with pytest.raises(ValueError):  # noqa: PT011 (each case has its own message)
                env.reset(**bad)
        *_, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
        assert not terminated
        if truncated:
            return k
    return None


@pytest.mark.parametrize(
    "bad",
    [
        {"seed": -1},
        {"seed": 1.5},
        {"options": {"no_such_option": 1}},
        {"options": {"scenario": "nominal"}},
        {"options": {"initial_tuning": (np.nan, 0.1)}},
    ],
    ids=["negative-seed", "float-seed", "unknown-option", "bad-scenario", "nan-tuning"],
)
@pytest.mark.filterwarnings("ignore:episode ran past horizon")
def test_a_refused_reset_does_not_restart_the_time_limit(bad):
    """The twin truncates at step 200; so must the env that refused a reset at step 150."""
    twin = _truncation_step(gym.make(ENV_ID), None, bad)
    assert twin == MAX_EPISODE_STEPS
    assert _truncation_step(gym.make(ENV_ID), 150, bad) == MAX_EPISODE_STEPS


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_a_longer_episode_and_the_old_id_keep_their_limit_too():
    for env_id in (ENV_ID, LEGACY_ENV_ID):
        env = gym.make(env_id, horizon=260, max_episode_steps=260)
        env.reset(seed=0)
        for k in range(1, 261):
            if k == 250:
                with pytest.raises(ValueError, match="seed"):
                    env.reset(seed=-3)
            truncated = env.step(np.zeros(2, dtype=np.float32))[3]
            assert truncated == (k == 260), k


@pytest.mark.filterwarnings("ignore:episode ran past horizon")
def test_a_directly_constructed_env_has_no_time_limit():
    """Without gym.make there is no TimeLimit, and the env adds none: as before."""
    env = ServoTuningEnv(horizon=5)
    env.reset(seed=0)
    assert not any(env.step(np.zeros(2))[3] for _ in range(12))


def test_a_valid_reset_through_gym_make_is_the_envs_own():
    a, b = gym.make(ENV_ID), gym.make(ENV_ID).unwrapped
    oa, _ = a.reset(seed=3, options={"initial_tuning": (0.4, 0.1)})
    ob, _ = b.reset(seed=3, options={"initial_tuning": (0.4, 0.1)})
    np.testing.assert_array_equal(oa, ob)


# --- 5. masked arrays ---------------------------------------------------------------


def _masked(shape):
    a = np.zeros(shape)
    a.reshape(-1)[0] = np.inf
    return np.ma.masked_invalid(a)


def test_a_masked_action_is_refused_by_every_env_face():
    """A masked inf passed ``isfinite().all()`` (the mask hides it) and reached the plant."""
    single = gym.make(ENV_ID)
    single.reset(seed=0)
    with pytest.raises(ValueError, match="masked array"):
        single.step(_masked((2,)))
    vec = ServoTuningVectorEnv(3)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="masked array"):
        vec.step(_masked((3, 2)))
    sb3 = ServoTuningVecEnv(3)
    sb3.reset()
    with pytest.raises(ValueError, match="masked array"):
        sb3.step_async(_masked((3, 2)))
    # a masked array with nothing masked is still refused: the type is the problem
    with pytest.raises(ValueError, match="masked array"):
        vec.step(np.ma.array(np.zeros((3, 2))))
    # and the env goes on as before
    obs, reward, *_ = vec.step(np.zeros((3, 2)))
    assert np.isfinite(obs).all()
    assert np.isfinite(reward).all()


# --- 6. the vacuum floor does not couple the envs of a batch -------------------------


@pytest.mark.parametrize("cavitation", [False, True])
def test_an_env_is_the_same_alone_and_in_a_batch_with_either_model(atlas_path, cavitation):
    """16 envs (the integrator's vector lanes) against each env alone (its scalar path).

    Before 0.2.1 the floor's ``(p - p_cav) / (-p_cav)`` was compiled with the reciprocal
    allowed (``arcp``) in one path and not the other: envs differed by up to 6.4e-6.
    """
    n = 16
    # the default atlas of each model (the shipped floored one with cavitation=True)
    kw = {"atlas": atlas_path if not cavitation else None, "cavitation": cavitation}
    batch = ServoTuningVectorEnv(n, **kw)
    alone = [ServoTuningVectorEnv(1, **kw) for _ in range(n)]
    ob, _ = batch.reset(seed=11)
    oa = [env.reset(seed=11 + b)[0][0] for b, env in enumerate(alone)]
    np.testing.assert_array_equal(ob, np.stack(oa))
    for a in random_actions(40, seed=5, shape=(n, 2)):
        ob = batch.step(a)[0]
        oa = [env.step(a[b : b + 1])[0][0] for b, env in enumerate(alone)]
        np.testing.assert_array_equal(ob, np.stack(oa))
