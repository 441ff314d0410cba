"""Property test: a refused or failed call leaves no trace, in the single, vector and SB3 envs.

Hypothesis (derandomised, bounded) draws sequences of calls: valid ones, invalid
ones (bad seeds, options, actions) and sabotaged ones (the integrator's tolerance
forced out of reach, a reward function or a scenario generator that raises in
the middle of the call).  Every call goes to the env under test; only the calls
that succeed also go to a twin built the same way.  After every call the two must
agree bit for bit -- plant state, tunings, tables, every generator's state,
pending seeds and options -- and every successful call must return the same bits.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from env_twins import (
    FlakyFixed,
    FlakyRandom,
    FlakyReward,
    Sabotage,
    assert_same_snapshot,
    fixed_set,
    same_result,
    snapshot,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from servo_env.envs.single import ServoTuningEnv
from servo_env.envs.vector import ServoTuningVectorEnv
from servo_env.model.integrator import IntegrationError
from servo_env.scenarios.scenario import Scenario

REFUSED = (ValueError, gym.error.Error)
FAILED = (IntegrationError, Sabotage)
SETTINGS = settings(
    max_examples=40,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
N = 3


def _tol(core, rtol, atol):
    object.__setattr__(core.cfg, "rtol", rtol)
    object.__setattr__(core.cfg, "atol", atol)


def sabotaged(kind):
    """A call made while one component of the env fails (``kind``), restored afterwards."""

    def wrap(call):
        def run(env, r):
            core = env._core
            if kind == "tolerance":
                _tol(core, 1e-30, 1e-30)
            elif kind == "reward":
                core.reward_fn.fail = True
            else:
                core.generator.fail = True
            try:
                return call(env, r)
            finally:
                _tol(core, 1e-6, 1e-8)
                core.reward_fn.fail = False
                core.generator.fail = False

        return run

    return wrap


def _scenario(r):
    v_off = float(r.uniform(0.12, 0.25))
    return Scenario.constant(
        v_off,
        0.4 * v_off,
        float(r.uniform(0.0, 0.2)),
        float(r.uniform(35, 55)),
        w=float(r.uniform(0.3, 0.9)),
        duration=1.0,
    )


# ----------------------------------------------------------------------------- single env
def _s_step(env, r):
    return env.step(r.uniform(-1.3, 1.3, 2))


SINGLE_VALID = [
    _s_step,
    _s_step,
    _s_step,
    _s_step,
    lambda env, r: env.step(r.uniform(-1, 1, 2).tolist()),
    lambda env, r: env.reset(seed=int(r.integers(1000))),
    lambda env, r: env.reset(),
    lambda env, r: env.reset(options={"initial_tuning": "nominal", "scenario": _scenario(r)}),
]
SINGLE_INVALID = [
    lambda env, r: env.step(np.zeros((2, 1))),
    lambda env, r: env.step(np.array([0.1 + 0j, 0.2])),
    lambda env, r: env.step(["0.1", "0.2"]),
    lambda env, r: env.step([True, 0.3]),
    lambda env, r: env.step([0.1, np.nan]),
    lambda env, r: env.reset(seed=-1),
    lambda env, r: env.reset(seed=2.5),
    lambda env, r: env.reset(seed="7"),
    lambda env, r: env.reset(seed=int(r.integers(100)), options="nominal"),
    lambda env, r: env.reset(seed=int(r.integers(100)), options={"scenario": 0}),
    lambda env, r: env.reset(seed=1, options={"initial_tuning": "10"}),
    lambda env, r: env.reset(options={"scenario": Scenario.constant(v_off=0.6)}),
    lambda env, r: env.reset(options={"seed": 1}),
]
SINGLE_SABOTAGED = [
    sabotaged("tolerance")(_s_step),
    sabotaged("reward")(_s_step),
    sabotaged("tolerance")(lambda env, r: env.reset(seed=int(r.integers(1000)))),
    sabotaged("tolerance")(lambda env, r: env.reset()),
    sabotaged("generator")(lambda env, r: env.reset(seed=int(r.integers(1000)))),
]


def make_single(atlas_path):
    return ServoTuningEnv(
        atlas=atlas_path,
        horizon=4,
        sensors="rig",
        reward=FlakyReward(),
        scenarios=FlakyRandom(),
        rate_limits=(2.0, 1.0),
    )


# ----------------------------------------------------------------------------- vector env
def _mask(r):
    m = r.random(N) < 0.5
    m[r.integers(N)] = True
    return m


def _v_step(env, r):
    return env.step(r.uniform(-1.2, 1.2, (N, 2)))


VECTOR_VALID = [
    _v_step,
    _v_step,
    _v_step,
    _v_step,
    _v_step,
    lambda env, r: env.reset(seed=int(r.integers(1000))),
    lambda env, r: env.reset(seed=[int(s) for s in r.integers(1000, size=N)]),
    lambda env, r: env.reset(options={"reset_mask": _mask(r)}),
    lambda env, r: env.reset(options={"scenario": [_scenario(r) for _ in range(N)]}),
]
VECTOR_INVALID = [
    lambda env, r: env.step(np.zeros((2, N))),
    lambda env, r: env.step(np.zeros((N, 2), complex)),
    lambda env, r: env.step(np.zeros((N, 2), bool)),
    lambda env, r: env.step(np.full((N, 2), "0")),
    lambda env, r: env.step(np.where(r.random((N, 2)) < 0.2, np.inf, 0.0) + np.array([0, np.nan])),
    lambda env, r: env.reset(seed=[10, 11, -1]),
    lambda env, r: env.reset(seed=[2, 2.9, 3]),
    lambda env, r: env.reset(seed=[1, "x", 3]),
    lambda env, r: env.reset(seed=[1, 2]),
    lambda env, r: env.reset(seed=-5),
    lambda env, r: env.reset(options=[{"scenario": None}]),
    lambda env, r: env.reset(options={"reset_mask": [1, 0, 1]}),
    lambda env, r: env.reset(options={"reset_mask": np.zeros(N, bool)}),
    lambda env, r: env.reset(options={"scenario": [_scenario(r)] * (N - 1)}),
    lambda env, r: env.reset(
        options={"scenario": [_scenario(r), _scenario(r), Scenario.constant(t_l=0.5)]}
    ),
]
VECTOR_SABOTAGED = [
    sabotaged("tolerance")(_v_step),
    sabotaged("reward")(_v_step),
    sabotaged("generator")(_v_step),  # fails only when the step autoresets an environment
    sabotaged("tolerance")(
        lambda env, r: env.reset(seed=[int(s) for s in r.integers(1000, size=N)])
    ),
    sabotaged("generator")(
        lambda env, r: env.reset(options={"reset_mask": np.array([True, False, True])})
    ),
]


def make_vector(atlas_path, mode):
    return ServoTuningVectorEnv(
        N,
        max_episode_steps=3,
        autoreset_mode=mode,
        atlas=atlas_path,
        sensors="rig",
        reward=FlakyReward(),
        scenarios=FlakyRandom(),
    )


# ----------------------------------------------------------------------------- SB3 VecEnv
SCS = fixed_set(8)


def _b_step(env, r):
    return env.step(r.uniform(-1.2, 1.2, (N, 2)))


def _b_reseed(env, r):
    env.seed(int(r.integers(1000)))
    env.set_options([{"scenario": int(i)} for i in r.integers(8, size=N)])


SB3_VALID = [
    _b_step,
    _b_step,
    _b_step,
    _b_step,
    _b_reseed,
    lambda env, r: env.reset(),
    lambda env, r: env.reset(),
    lambda env, r: env.set_options({"initial_tuning": "nominal"}),
]
SB3_INVALID = [
    lambda env, r: env.step_async(np.zeros((2, N))),
    lambda env, r: env.step(np.zeros(2 * N)),
    lambda env, r: env.step(np.zeros((N, 2), complex)),
    lambda env, r: env.seed(-1),
    lambda env, r: env.seed(1.5),
    lambda env, r: env.set_options([{"scenario": 5}] * (N - 1) + [{"scenario": 99}]),
    lambda env, r: env.set_options([{"scenario": 1}] * (N - 1)),
    lambda env, r: env.set_options("scenario"),
    lambda env, r: env.set_options({"initial_tuning": (9.0, 0.1)}),
]
SB3_SABOTAGED = [
    sabotaged("tolerance")(_b_step),
    sabotaged("reward")(_b_step),
    sabotaged("generator")(_b_step),
    sabotaged("tolerance")(lambda env, r: env.reset()),  # pending seeds/options stay pending
    sabotaged("generator")(lambda env, r: env.reset()),
]


def make_sb3(atlas_path):
    from servo_env.envs.sb3 import ServoTuningVecEnv

    return ServoTuningVecEnv(
        N,
        max_episode_steps=3,
        atlas=atlas_path,
        sensors="rig",
        reward=FlakyReward(),
        scenarios=FlakyFixed(SCS),
    )


# ----------------------------------------------------------------------------- the property
def run_against_twin(env, twin, start, valid, invalid, sabotage, program):
    """Drive ``env`` with ``program`` and ``twin`` with only its successful calls."""
    same_result(start(env), start(twin))
    ops = (
        [("valid", f) for f in valid]
        + [("invalid", f) for f in invalid]
        + [("sabotage", f) for f in sabotage]
    )
    counts = {"valid": 0, "invalid": 0, "sabotage": 0, "failed": 0}
    for which, seed in program:
        kind, call = ops[which % len(ops)]
        counts[kind] += 1
        if kind == "valid":
            same_result(
                call(env, np.random.default_rng(seed)), call(twin, np.random.default_rng(seed))
            )
        elif kind == "invalid":
            with pytest.raises(REFUSED):
                call(env, np.random.default_rng(seed))
        else:
            try:
                got = call(env, np.random.default_rng(seed))
            except FAILED:
                counts["failed"] += 1
            else:  # the sabotaged part was not reached: a normal call
                same_result(got, call(twin, np.random.default_rng(seed)))
        assert_same_snapshot(snapshot(twin), snapshot(env))
    return counts


program_st = st.lists(
    st.tuples(st.integers(0, 10**6), st.integers(0, 2**31)), min_size=4, max_size=14
)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # episodes run past horizon=4 on purpose
        yield


@pytest.mark.slow
@SETTINGS
@given(program=program_st)
def test_single_env_refused_calls_leave_no_trace(atlas_path, program):
    run_against_twin(
        make_single(atlas_path),
        make_single(atlas_path),
        lambda e: e.reset(seed=0),
        SINGLE_VALID,
        SINGLE_INVALID,
        SINGLE_SABOTAGED,
        program,
    )


@pytest.mark.slow
@SETTINGS
@given(program=program_st, mode=st.sampled_from(["NextStep", "SameStep"]))
def test_vector_env_refused_calls_leave_no_trace(atlas_path, program, mode):
    run_against_twin(
        make_vector(atlas_path, mode),
        make_vector(atlas_path, mode),
        lambda e: e.reset(seed=0),
        VECTOR_VALID,
        VECTOR_INVALID,
        VECTOR_SABOTAGED,
        program,
    )


@pytest.mark.slow
@SETTINGS
@given(program=program_st)
def test_sb3_vec_env_refused_calls_leave_no_trace(atlas_path, program):
    def start(e):
        e.seed(0)
        return e.reset()

    run_against_twin(
        make_sb3(atlas_path),
        make_sb3(atlas_path),
        start,
        SB3_VALID,
        SB3_INVALID,
        SB3_SABOTAGED,
        program,
    )


def test_every_kind_of_call_is_exercised(atlas_path):
    """A fixed program through every op of each env: the property's catalogue is reachable."""
    for make, start, lists in (
        (
            lambda: make_single(atlas_path),
            lambda e: e.reset(seed=0),
            (SINGLE_VALID, SINGLE_INVALID, SINGLE_SABOTAGED),
        ),
        (
            lambda: make_vector(atlas_path, "NextStep"),
            lambda e: e.reset(seed=0),
            (VECTOR_VALID, VECTOR_INVALID, VECTOR_SABOTAGED),
        ),
        (
            lambda: make_sb3(atlas_path),
            lambda e: (e.seed(0), e.reset())[1],
            (SB3_VALID, SB3_INVALID, SB3_SABOTAGED),
        ),
    ):
        total = sum(len(x) for x in lists)
        program = [(i, 1000 + i) for i in range(total)] + [(0, 7), (0, 8), (0, 9)]
        counts = run_against_twin(make(), make(), start, *lists, program)
        assert counts["invalid"] == len(lists[1]), counts
        assert counts["failed"] >= 3, counts
