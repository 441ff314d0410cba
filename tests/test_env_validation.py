"""Issue 12, environment part: every entry point validates first, and a failed call changes nothing.

One test per defect the issue lists (each failed on the code before the fix), plus
the integrator tolerances the config admits, measured where they stop working.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import random_actions
from env_twins import (
    FlakyFixed,
    assert_same_snapshot,
    fixed_set,
    same_result,
    snapshot,
)

from servo_env.common.checks import ResetNeededError, SeedError
from servo_env.envs.config import EnvConfig, rtol_floor
from servo_env.envs.single import ServoTuningEnv
from servo_env.envs.vector import ServoTuningVectorEnv
from servo_env.model.integrator import IntegrationError
from servo_env.scenarios.generators import RandomScenarios
from servo_env.scenarios.scenario import Scenario


def sb3_env(n, atlas_path, **kw):
    from servo_env.envs.sb3 import ServoTuningVecEnv

    return ServoTuningVecEnv(n, atlas=atlas_path, **kw)


def force_tolerances(core, rtol, atol):
    """Bypass EnvConfig's check (it refuses these): the integrator must then really fail."""
    object.__setattr__(core.cfg, "rtol", rtol)
    object.__setattr__(core.cfg, "atol", atol)


# ----------------------------------------------------------------------------- seeds
def test_vector_reset_with_a_bad_seed_in_the_list_changes_nothing(atlas_path):
    v = ServoTuningVectorEnv(4, atlas=atlas_path)
    twin = ServoTuningVectorEnv(4, atlas=atlas_path)
    v.reset(seed=0)
    twin.reset(seed=0)
    acts = random_actions(6, seed=1, shape=(4, 2))
    same_result(v.step(acts[0]), twin.step(acts[0]))
    before = snapshot(v)
    for bad, what in (
        ([10, 11, 12, -1], "environment 3"),
        ([10, "x", 12, 13], "environment 1"),
        ([2, 2.9, 1, 0], "environment 1"),
        ([0, True, 1, 2], "environment 1"),
    ):
        with pytest.raises(ValueError, match=what) as e:
            v.reset(seed=bad)
        assert isinstance(e.value, gym.error.Error)  # what Gymnasium's seeding raises
        assert_same_snapshot(before, snapshot(v))
    for a in acts[1:]:  # env 0 went on as if the calls had never been made
        same_result(v.step(a), twin.step(a))


def test_float_seeds_are_refused_not_truncated(atlas_path):
    v = ServoTuningVectorEnv(2, atlas=atlas_path)
    with pytest.raises(
        ValueError,
        match=r"seed\[1\] \(environment 1\) must be None or an "
        r"integer >= 0; got 2.9",
    ):
        v.reset(seed=[2, 2.9])
    env = ServoTuningEnv(atlas=atlas_path)
    for bad in (2.0, np.float64(3), "7", True, -1, [1]):
        with pytest.raises(SeedError, match="seed must be None or an integer >= 0"):
            env.reset(seed=bad)
    assert env._np_random is None
    assert not env._core.started.any()
    # numpy integers are integers
    o1, _ = env.reset(seed=np.int64(5))
    o2, _ = ServoTuningEnv(atlas=atlas_path).reset(seed=5)
    assert np.array_equal(o1, o2)
    v.reset(seed=[np.uint32(4), None])


def test_single_env_bad_options_do_not_reseed(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path)
    twin = ServoTuningEnv(atlas=atlas_path)
    env.reset(seed=1)
    twin.reset(seed=1)
    env.step(np.zeros(2))
    twin.step(np.zeros(2))
    before = snapshot(env)
    for bad in (
        {"initial_tuning": (9.0, 0.2)},
        {"scenario": 0},
        {"senario": None},
        "nominal",
        ["scenario"],
        {"initial_tuning": "10"},
    ):
        with pytest.raises(ValueError, match="options"):
            env.reset(seed=2, options=bad)
        assert_same_snapshot(before, snapshot(env))
    same_result(env.reset(), twin.reset())  # the unseeded stream continues untouched
    same_result(env.step(np.ones(2)), twin.step(np.ones(2)))


# ----------------------------------------------------------------------------- SB3 VecEnv
def test_sb3_set_options_validates_now_and_stores_nothing_bad(atlas_path):
    scs = fixed_set(8)
    v = sb3_env(4, atlas_path, scenarios=scs)
    twin = sb3_env(4, atlas_path, scenarios=scs)
    for e in (v, twin):
        e.seed(3)
        e.reset()
        e.step(np.zeros((4, 2)))
    before = snapshot(v)
    with pytest.raises(
        ValueError,
        match=r"options\[3\]\['scenario'\] \(environment 3\) must be "
        r"in \[0, 7\]; got 99",
    ):
        v.set_options([{"scenario": 5}] * 3 + [{"scenario": 99}])
    with pytest.raises(ValueError, match="list of 4 dicts"):
        v.set_options([{"scenario": 1}] * 3)  # was an IndexError at reset()
    with pytest.raises(ValueError, match="options must be None, a dict"):
        v.set_options("scenario")
    with pytest.raises(ValueError, match="initial_tuning"):
        v.set_options({"initial_tuning": "10"})
    with pytest.raises(SeedError, match="seed must be None or an integer >= 0"):
        v.seed(-1)
    with pytest.raises(SeedError):
        v.seed(2.5)
    assert_same_snapshot(before, snapshot(v))
    same_result(v.reset(), twin.reset())  # nothing stored poisons the next reset
    for e in (v, twin):
        e.seed(9)
        e.set_options([{"scenario": i} for i in range(4)])
    same_result(v.reset(), twin.reset())
    assert [s for s in v.get_attr("scenario")] == scs[:4]


def test_sb3_reset_with_per_env_options_is_all_or_nothing(atlas_path, monkeypatch):
    """The integrator fails on env 3's scenario: envs 0-2 must not have been reset either."""
    import servo_env.envs.core as tc

    scs = fixed_set(4)
    odd = Scenario.constant(0.2, 0.1, w=0.777, duration=2.0)
    v = sb3_env(4, atlas_path, scenarios=[*scs, odd])
    v.seed(1)
    v.reset()
    v.step(np.zeros((4, 2)))
    before = snapshot(v)
    real = tc.simulate

    def failing_on_odd(state, prm, inp, *args, **kwargs):
        from servo_env.model.signals import IN_W

        if np.any(inp[:, IN_W] == 0.777):
            raise IntegrationError("integration failed for plants [3]; state unchanged")
        return real(state, prm, inp, *args, **kwargs)

    monkeypatch.setattr(tc, "simulate", failing_on_odd)
    v.seed(20)
    v.set_options([{"scenario": 0}, {"scenario": 1}, {"scenario": 2}, {"scenario": 4}])
    stored = snapshot(v)
    with pytest.raises(IntegrationError):
        v.reset()
    assert_same_snapshot(stored, snapshot(v))  # seeds and options kept for a retry
    assert_same_snapshot(
        {k: x for k, x in before.items() if k not in ("_seeds", "_options")},
        {k: x for k, x in snapshot(v).items() if k not in ("_seeds", "_options")},
    )
    monkeypatch.setattr(tc, "simulate", real)
    v.set_options([{"scenario": i} for i in range(4)])
    v.reset()
    assert v.get_attr("scenario") == scs


def test_sb3_refuses_a_transposed_action_array(atlas_path):
    v = sb3_env(4, atlas_path)
    v.seed(0)
    v.reset()
    a = np.arange(8.0).reshape(4, 2) / 10
    before = snapshot(v)
    for bad in (a.T, a.ravel(), a[:, :1], a.astype(complex), a.astype(str), a > 0.3):
        with pytest.raises(ValueError, match="actions"):
            v.step_async(bad)
        assert_same_snapshot(before, snapshot(v))
    v.step(a)


def test_sb3_step_with_autoreset_is_all_or_nothing(atlas_path):
    scs = fixed_set(4)
    gen, gen2 = FlakyFixed(scs), FlakyFixed(scs)
    v = sb3_env(3, atlas_path, scenarios=gen, max_episode_steps=2)
    twin = sb3_env(3, atlas_path, scenarios=gen2, max_episode_steps=2)
    for e in (v, twin):
        e.seed(4)
        e.reset()
    a = np.zeros((3, 2))
    same_result(v.step(a), twin.step(a))
    before = snapshot(v)
    gen.fail = True  # the autoreset that follows the last step fails
    from env_twins import Sabotage

    with pytest.raises(Sabotage):
        v.step(a)
    gen.fail = False
    assert_same_snapshot(before, snapshot(v))
    same_result(v.step(a), twin.step(a))


# ----------------------------------------------------------------------------- single env
def test_single_env_refuses_wrong_shapes_and_non_real_actions(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path)
    env.reset(seed=0)
    before = snapshot(env)
    for bad in (
        np.zeros((2, 1)),
        np.zeros((1, 2)),
        np.zeros(3),
        0.5,
        ["0.1", "0.2"],
        np.array([0.1 + 1j, 0.2]),
        np.array([True, False]),
        [True, 0.5],
        [None, 0.1],
        "ab",
    ):
        with pytest.raises(ValueError, match="actions"):
            env.step(bad)
        assert_same_snapshot(before, snapshot(env))
    env.step([0.1, -0.2])  # a list of numbers is fine
    env.step(np.array([1, 0], dtype=np.int32))


def test_vector_env_refuses_non_real_actions(atlas_path):
    v = ServoTuningVectorEnv(2, atlas=atlas_path)
    v.reset(seed=0)
    before = snapshot(v)
    for bad in (
        np.zeros((2, 2), complex),
        np.zeros((2, 2), bool),
        np.full((2, 2), "0.1"),
        np.zeros((2, 2)).T[:1],
        [[0.1, 0.2], [True, 0.1]],
    ):
        with pytest.raises(ValueError, match="actions"):
            v.step(bad)
        assert_same_snapshot(before, snapshot(v))


def test_non_dict_options_raise_value_error(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path)
    v = ServoTuningVectorEnv(2, atlas=atlas_path)
    for call in (
        lambda: env.reset(options="nominal"),
        lambda: env.reset(options=[1]),
        lambda: v.reset(options=5),
        lambda: v.reset(options={"reset_mask": [1, 0]}),
        lambda: v.reset(options={"reset_mask": np.zeros(2, bool)}),
    ):
        with pytest.raises(ValueError, match="options"):
            call()


def test_render_before_reset_names_the_fix(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path, render_mode="rgb_array")
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.render()
    with pytest.raises(ResetNeededError, match="reset"):  # a RuntimeError, as before
        env.step(np.zeros(2))


def test_integration_error_during_reset_rolls_back(atlas_path):
    """Absurd tolerances: the warm-up of the reset really fails; nothing may change."""
    env = ServoTuningEnv(atlas=atlas_path)
    force_tolerances(env._core, 1e-30, 1e-30)
    with pytest.raises(IntegrationError):
        env.reset(seed=0)
    assert not env._core.started.any()
    assert env._np_random is None
    with pytest.raises(ResetNeededError):
        env.step(np.zeros(2))  # was accepted after the failed reset
    env2 = ServoTuningEnv(atlas=atlas_path, sensors="rig")
    twin = ServoTuningEnv(atlas=atlas_path, sensors="rig")
    for e in (env2, twin):
        e.reset(seed=3)
        e.step(np.array([0.2, 0.1]))
    before = snapshot(env2)
    force_tolerances(env2._core, 1e-30, 1e-30)
    with pytest.raises(IntegrationError):
        env2.reset(seed=4, options={"initial_tuning": "nominal"})
    with pytest.raises(IntegrationError):
        env2.reset()
    with pytest.raises(IntegrationError):
        env2.step(np.array([-0.5, 0.5]))
    assert_same_snapshot(before, snapshot(env2))
    force_tolerances(env2._core, 1e-6, 1e-8)
    for a in random_actions(3, seed=2):
        same_result(env2.step(a), twin.step(a))
    same_result(env2.reset(), twin.reset())


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"initial_tuning": "10"}, "initial_tuning"),
        ({"initial_tuning": (0.5,)}, "initial_tuning"),
        ({"initial_tuning": (0.5, "0.1")}, "initial_tuning"),
        ({"initial_tuning": (math.nan, 0.1)}, "initial_tuning"),
        ({"rate_limits": "12"}, "rate_limits"),
        ({"rate_limits": (1.0, 2.0, 3.0)}, "rate_limits"),
        ({"rate_limits": (math.nan, 1.0)}, "rate_limits"),
        ({"rate_limits": (True, 1.0)}, "rate_limits"),
        ({"x0_range": "ab"}, "x0_range"),
        ({"x0_range": (0.1, math.inf)}, "x0_range"),
        ({"p_r_range": [0.0]}, "p_r_range"),
        ({"frequency": (0.5,)}, "frequency"),
        ({"frequency": (0.5, 0.6, 0.7)}, "frequency"),
        ({"frequency": "0.5"}, "frequency"),
        ({"frequency": (0.9, 0.5)}, "w must be a value or"),
        ({"waveform": 5}, "waveform"),
        ({"waveform": ("sine", 3)}, "waveform"),
        ({"waveform": ()}, "waveform"),
        ({"control_interval": "0.1"}, "control_interval"),
        ({"control_interval": True}, "control_interval"),
        ({"relief_sag": math.nan}, "relief_sag"),
        ({"relief_sag": 0.5}, "relief_sag"),
        ({"dcv_delay": "0"}, "dcv_delay"),
        ({"horizon": 200.0}, "horizon"),
        ({"n_samples": True}, "n_samples"),
        ({"observe_temperature": 1}, "observe_temperature"),
        ({"num_threads": 1.0}, "num_threads"),
        ({"rtol": 1e-30, "atol": 1e-30}, "rtol"),
        ({"rtol": "1e-6"}, "rtol"),
        ({"atol": 1e-30}, "atol"),
        ({"atol": 0.5}, "atol"),
        ({"sensors": {"ripple": "0.1"}}, "sensors.ripple"),
        ({"scenarios": 5}, "scenarios"),
        ({"scenarios": []}, "scenarios"),
        ({"scenarios": [Scenario.constant(), "x"]}, "scenarios"),
    ],
)
def test_config_refuses_what_it_used_to_misread(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EnvConfig(**kwargs)


def test_config_pairs_are_stored_as_float_tuples():
    cfg = EnvConfig(
        x0_range=np.array([0.1, 1.0]),
        p_r_range=[0, 0.4],
        rate_limits=[1, math.inf],
        initial_tuning=[0.5, 0.2],
        frequency=[0.3, 0.6],
    )
    assert cfg.x0_range == (0.1, 1.0)
    assert cfg.p_r_range == (0.0, 0.4)
    assert cfg.rate_limits == (1.0, math.inf)
    assert cfg.initial_tuning == (0.5, 0.2)
    assert cfg.frequency == (0.3, 0.6)
    assert all(type(x) is float for x in (*cfg.x0_range, *cfg.p_r_range))


def test_scenarios_directory_and_atlas_of_wrong_type(atlas_path, tmp_path):
    with pytest.raises(ValueError, match=r"scenarios.*a directory"):
        ServoTuningEnv(atlas=atlas_path, scenarios=str(tmp_path))
    with pytest.raises(ValueError, match=r"scenarios.*a directory"):
        ServoTuningEnv(atlas=atlas_path, scenarios=tmp_path)
    with pytest.raises(ValueError, match=r"atlas must be None.*got int 5"):
        ServoTuningEnv(atlas=5)
    with pytest.raises(ValueError, match=r"atlas file .* is a directory"):
        ServoTuningEnv(atlas=tmp_path)


def test_vector_constructor_and_mask_checks(atlas_path):
    with pytest.raises(ValueError, match="num_envs"):
        ServoTuningVectorEnv(2.0, atlas=atlas_path)
    with pytest.raises(ValueError, match="max_episode_steps"):
        ServoTuningVectorEnv(2, max_episode_steps=True, atlas=atlas_path)
    v = ServoTuningVectorEnv(3, atlas=atlas_path)
    with pytest.raises(ValueError, match="one entry per environment reset"):
        v.reset(options={"scenario": [Scenario.constant()] * 2})
    v.reset(seed=1, options={"reset_mask": np.array([True, False, True])})
    assert v.core.started.tolist() == [True, False, True]


# ----------------------------------------------------------------------------- tolerances
def test_rtol_floor_is_the_documented_one():
    assert rtol_floor(200, 0.1) == pytest.approx(1.387e-10, rel=1e-3)
    assert rtol_floor(10**6, 0.1) == pytest.approx(6.93e-7, rel=1e-2)
    assert rtol_floor(10, 0.1) == 1e-10
    EnvConfig(rtol=1.4e-10, atol=1e-14)
    EnvConfig(horizon=10**6)  # the default rtol 1e-6 still holds over the longest horizon
    with pytest.raises(ValueError, match=r"rtol must be a number in \[1.39e-10, 0.01\]"):
        EnvConfig(rtol=1e-10)
    with pytest.raises(ValueError, match="horizon 1000000"):
        EnvConfig(horizon=10**6, rtol=5e-7)


def test_the_tightest_admitted_tolerances_are_met(atlas_path):
    """At the floor for 200 steps, every waveform: the integrator meets it to the end."""
    scen = RandomScenarios(
        waveform=("sine", "square", "two_step"), w=(0.05, 3.0), min_segment=0.2, segment_mean=1.0
    )
    lo = rtol_floor(200, 0.1)
    v = ServoTuningVectorEnv(
        8,
        max_episode_steps=200,
        atlas=atlas_path,
        scenarios=scen,
        rtol=lo,
        atol=1e-14,
        dcv_delay=0.008,
    )
    v.reset(seed=0)
    rng = np.random.default_rng(0)
    for k in range(200):
        a = rng.uniform(-1, 1, (8, 2))
        v.step(np.sign(a) if k % 3 == 0 else a)
    assert np.all(v.core.k == 200)


def test_a_tolerance_below_the_floor_does_fail(atlas_path):
    """The floor is not arbitrary: at a tenth of it the integrator gives up within the episode."""
    scen = RandomScenarios(waveform="square", w=(0.05, 3.0), min_segment=0.2, segment_mean=1.0)
    v = ServoTuningVectorEnv(8, max_episode_steps=200, atlas=atlas_path, scenarios=scen)
    force_tolerances(v.core, rtol_floor(200, 0.1) / 10, 1e-14)
    v.reset(seed=0)

    def run_episode():
        for _ in range(200):
            v.step(np.random.default_rng(1).uniform(-1, 1, (8, 2)))

    with pytest.raises(IntegrationError):
        run_episode()
