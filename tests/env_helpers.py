"""Helpers of the environment tests: rollouts and random actions."""

from __future__ import annotations

import numpy as np


def rollout(env, actions, seed):
    """Observations, rewards and infos of a single env over ``actions`` from ``reset(seed)``."""
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for a in actions:
        out.append(env.step(a))
    return out


def same(a, b):
    """Whether two arrays (or array-likes) are equal element for element, shape included."""
    return np.array_equal(np.asarray(a), np.asarray(b))


def random_actions(n, seed=0, shape=(2,), lo=-1.0, hi=1.0):
    """``n`` uniform random actions of ``shape`` in ``[lo, hi]``, float32, from ``seed``."""
    return np.random.default_rng(seed).uniform(lo, hi, (n, *shape)).astype(np.float32)
