"""Helpers for the refused-call tests: full snapshots of an env, twins, sabotage switches."""

from __future__ import annotations

import numpy as np

from servo_env.envs.reward import ZoneMarginReward
from servo_env.scenarios.generators import FixedScenarios, RandomScenarios
from servo_env.scenarios.scenario import Scenario

CORE_ARRAYS = (
    "u",
    "x0",
    "pr",
    "k",
    "n_clipped",
    "angle",
    "obs",
    "samples",
    "cmd",
    "readings",
    "prm",
    "inp",
    "table",
    "started",
)


class Sabotage(RuntimeError):
    """Raised by a sabotaged component in the middle of a call."""


class FlakyReward(ZoneMarginReward):
    """The default reward, raising :class:`Sabotage` while ``fail`` is set (after the plant ran)."""

    fail = False

    def __call__(self, q, travel):
        if self.fail:
            raise Sabotage("reward function failed")
        return super().__call__(q, travel)


class FlakyRandom(RandomScenarios):
    """The default scenarios, raising :class:`Sabotage` in ``sample`` while ``fail`` is set."""

    fail = False

    def sample(self, rng, duration, dt=None):
        if self.fail:
            raise Sabotage("scenario generator failed")
        return super().sample(rng, duration, dt)


class FlakyFixed(FixedScenarios):
    fail = False

    def sample(self, rng, duration, dt=None):
        if self.fail:
            raise Sabotage("scenario generator failed")
        return super().sample(rng, duration, dt)


def fixed_set(n=8, seed=5):
    return RandomScenarios().sample_many(n, seed=seed, duration=2.0, dt=0.1)


def _rng_state(g):
    return None if g is None else g.bit_generator.state


def snapshot(env) -> dict:
    """Everything a later call can depend on, of a single, gymnasium-vector or SB3 env."""
    core = env._core
    s = {name: np.array(getattr(core, name), copy=True) for name in CORE_ARRAYS}
    s["y"], s["t"], s["aux"] = core.state.y.copy(), core.state.t.copy(), core.state.aux.copy()
    s["rngs"] = [_rng_state(g) for g in core.rngs]
    s["noise_rngs"] = [_rng_state(g) for g in core.noise_rngs]
    s["scenarios"] = list(core.scenarios)
    for attr in ("_np_random_seed", "_seeds", "_options", "_autoreset"):
        if hasattr(env, attr):
            v = getattr(env, attr)
            s[attr] = np.array(v, copy=True) if isinstance(v, np.ndarray) else repr(v)
    if getattr(env, "_np_random", None) is not None:
        s["_np_random"] = env._np_random.bit_generator.state
    if hasattr(env, "_actions"):
        s["_actions"] = None if env._actions is None else np.array(env._actions, copy=True)
    return s


def assert_same_snapshot(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert isinstance(x, np.ndarray), k
            assert isinstance(y, np.ndarray), k
            assert x.shape == y.shape, k
            assert x.dtype == y.dtype, k
            assert np.array_equal(x, y), k
        else:
            assert x == y, k


def same_result(r1, r2):
    """Bit-for-bit equality of two step/reset results (arrays, numbers, nested infos)."""
    if isinstance(r1, (tuple, list)):
        assert type(r1) is type(r2)
        assert len(r1) == len(r2)
        for a, b in zip(r1, r2, strict=True):
            same_result(a, b)
    elif isinstance(r1, dict):
        assert r1.keys() == r2.keys()
        for k in r1:
            same_result(r1[k], r2[k])
    elif isinstance(r1, np.ndarray):
        assert r1.dtype == r2.dtype
        assert r1.shape == r2.shape
        if r1.dtype == object:
            for a, b in zip(r1.ravel(), r2.ravel(), strict=True):
                same_result(a, b)
        else:
            assert np.array_equal(r1, r2)
    elif isinstance(r1, Scenario):
        assert r1 == r2
    else:
        assert r1 == r2 or (r1 != r1 and r2 != r2), (r1, r2)
