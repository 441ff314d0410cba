"""Shared fixtures for the environment tests (imported by test_env*.py)."""

from __future__ import annotations

import numpy as np
import pytest

from servo_env.atlas.atlas import Atlas, default_path
from servo_env.atlas.build import compute
from servo_env.atlas.grid import QUICK_GRID


@pytest.fixture(scope="session")
def atlas_path(tmp_path_factory):
    """The shipped atlas if it exists, else a quick one computed once for the session."""
    p = default_path()
    if p.exists():
        return str(p)
    out = tmp_path_factory.mktemp("atlas") / "atlas_quick.npz"
    compute(QUICK_GRID, progress=False).save(out)
    return str(out)


@pytest.fixture(scope="session")
def atlas(atlas_path):
    return Atlas.load(atlas_path)


def rollout(env, actions, seed):
    """Observations, rewards and infos of a single env over ``actions`` from ``reset(seed)``."""
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for a in actions:
        out.append(env.step(a))
    return out


def random_actions(n, seed=0, shape=(2,), lo=-1.0, hi=1.0):
    return np.random.default_rng(seed).uniform(lo, hi, (n, *shape)).astype(np.float32)
