"""Property tests of servo_env/ServoTuning-v1: 10^5 random steps stay finite and physical.

Bounds asserted on every sample of speed and pressure (not only the observed ones):

* pressures ``>= -P_MAX``: the env's default plant is the thesis's, with no
  pressure floor, so a chamber pumped out by the motor goes below tank pressure;
  the energy argument below bounds ``|p|`` whatever its sign (``E`` holds ``p^2``).
  With ``cavitation=True`` the floor is ``P_CAV`` (vacuum), tested separately.
* pressures ``<= P_MAX = sqrt(1 + alpha^2 PHI_MAX^2 / 2) = 3.1``: above supply is
  physical here -- when ``x0`` closes on a spinning motor, the outlet chamber is
  pumped by the motor's inertia (the motor works as a pump against a closing
  valve).  The lossless worst case, outlet blocked and inlet at ``p = 0``,
  conserves ``p2^2/2 + alpha^2 phi^2/4``, so from supply pressure at speed
  ``phi`` the peak is ``sqrt(1 + alpha^2 phi^2 / 2)``; leakage, relief flow and
  viscous friction only lower it.  Measured max over these runs: 2.33.
* speed ``|phi| <= PHI_MAX = 0.5``: the largest command of the default ranges,
  0.45, gives a steady no-load speed of 0.46 at the widest orifice; measured
  transient max 0.48.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from servo_env.envs.vector import ServoTuningVectorEnv
from servo_env.model.packing import P1, P2, P_CAV, PHI
from servo_env.scenarios.generators import RandomScenarios

ALPHA = 8.30
PHI_MAX = 0.5
P_MAX = math.sqrt(1 + ALPHA**2 * PHI_MAX**2 / 2)
P_MIN = -P_MAX
P_MIN_FLOORED = P_CAV - 1e-12


def _config(rng):
    """A random configuration: waveform, ranges that cross zero, sensors, sag, DCV, limits."""
    wave = rng.choice(["sine", "square", "two_step", "mixed"])
    scen = RandomScenarios(
        # The atlas (hence the env) covers v_amp / v_off in [0.25, 0.70]; the null
        # region and DCV switching are exercised on the plant itself (test_plant.py).
        amp_ratio=(0.25, float(rng.choice([0.5, 0.7]))),
        waveform=("sine", "square", "two_step") if wave == "mixed" else str(wave),
        w=(0.05, 3.0),
        segment_mean=float(rng.choice([1.0, 4.0])),
        min_segment=0.2,
        hold=float(rng.choice([0.1, 0.5])),
    )
    return dict(
        scenarios=scen,
        control_interval=float(rng.choice([0.05, 0.1, 0.2])),
        n_samples=int(rng.choice([4, 8, 16, 32])),
        sensors=rng.choice([None, "rig"]),
        relief_sag=float(rng.choice([0.0, 0.06])),
        dcv_delay=float(rng.choice([0.0, 0.004, 0.008, 0.012])),
        rate_limits=None
        if rng.random() < 0.5
        else (float(rng.uniform(0.2, 3.0)), float(rng.uniform(0.1, 1.0))),
        reward=str(rng.choice(["zone_margin", "gain_subject_to_peak"])),
        initial_tuning=str(rng.choice(["random", "nominal"])),
        observe_temperature=bool(rng.random() < 0.5),
    )


def _check_step(v, obs, reward, info):
    core = v.core
    s = core.samples
    assert np.isfinite(s).all()
    assert np.isfinite(obs).all()
    assert np.isfinite(reward).all()
    p = s[:, :, [P1, P2]]
    assert p.min() >= (P_MIN_FLOORED if core.cfg.cavitation else P_MIN), p.min()
    assert p.max() <= P_MAX, p.max()
    assert np.abs(s[:, :, PHI]).max() <= PHI_MAX
    assert v.single_observation_space.contains(obs[0])
    assert np.all(np.abs(obs) <= v.single_observation_space.high[0])
    lo, hi = core.reward_fn.reward_range
    assert np.all((reward >= lo) & (reward <= hi))
    for k in ("gain_advantage_db", "peak_margin_db", "zone_margin_db", "travel"):
        assert np.isfinite(info[k]).all()
    for group in ("condition", "tuning"):
        for k, val in info[group].items():
            if not k.startswith("_"):
                assert np.isfinite(val).all()
    assert np.array_equal(info["in_zone"], info["zone_margin_db"] >= 0)
    return p.min(), p.max(), np.abs(s[:, :, PHI]).max()


@pytest.mark.slow
def test_1e5_random_steps_finite_and_in_bounds(atlas_path):
    rng = np.random.default_rng(2024)
    n_envs, n_steps, n_cfg = 64, 400, 4
    total = 0
    extremes = [np.inf, -np.inf, 0.0]
    for _ in range(n_cfg):
        v = ServoTuningVectorEnv(
            n_envs,
            max_episode_steps=int(rng.choice([50, 100, 200])),
            atlas=atlas_path,
            **_config(rng),
        )
        v.reset(seed=int(rng.integers(1 << 31)))
        for k in range(n_steps):
            a = rng.uniform(-1.5, 1.5, (n_envs, 2))
            if k % 3 == 0:
                a = np.sign(a)  # bang-bang: the harshest set-point moves
            if k % 50 == 7:
                a[:4] *= 1e6  # far out of range: clipped
            obs, reward, term, _trunc, info = v.step(a)
            assert not term.any()
            lo, hi, ph = _check_step(v, obs, reward, info)
            extremes = [min(extremes[0], lo), max(extremes[1], hi), max(extremes[2], ph)]
            total += n_envs
    assert total >= 10**5
    print(
        f"\n{total} steps: p in [{extremes[0]:.6f}, {extremes[1]:.3f}], |phi| <= {extremes[2]:.3f}"
    )


@settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(seed=st.integers(0, 2**31 - 1), actions=st.sampled_from(["uniform", "bang", "still"]))
def test_any_configuration_runs_physically(atlas_path, seed, actions):
    rng = np.random.default_rng(seed)
    # A third of the draws run the vacuum-floored model on its own shipped atlas.
    cav = bool(rng.random() < 1 / 3)
    v = ServoTuningVectorEnv(
        8, max_episode_steps=10, atlas=None if cav else atlas_path, cavitation=cav, **_config(rng)
    )
    v.reset(seed=seed)
    for _ in range(25):
        if actions == "uniform":
            a = rng.uniform(-1, 1, (8, 2))
        elif actions == "bang":
            a = rng.choice([-1.0, 1.0], (8, 2))
        else:
            a = np.zeros((8, 2))
        obs, reward, _, _, info = v.step(a)
        _check_step(v, obs, reward, info)
