"""The JAX twin (``servo_env.jax``) against the numba env it mirrors.

* the right-hand side, ``servo_env.jax.equations.rhs`` against ``model.equations.rhs``,
  on random states, parameters and inputs of every branch: 1e-12;
* the atlas spline against ``AtlasLookup``: 1e-9 dB, outside the grid too;
* the integrator against the numba kernel, DCV delay and vacuum floor on: the same
  accepted and rejected steps, samples within 1e-10;
* the reset's equilibrium against ``model.equilibrium`` (its fallback included);
* whole episodes (``jax_twin_helpers.agreement``): two test scenarios (one nominal, one
  drifting) with ``zone-oracle``'s and random actions, ideal and realistic.

Compiled programs are cached on disk (``.pytest_cache/d/jax``), so only a cold run pays
the compile.
"""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax")
jnp = pytest.importorskip("jax.numpy")

from jax_twin_helpers import COMBOS, agreement  # noqa: E402

import servo_env.jax as sj  # noqa: E402
from servo_env.jax.equations import rhs  # noqa: E402
from servo_env.model import equations  # noqa: E402
from servo_env.model.packing import N_STATE, P_EPS_INV, pack_params  # noqa: E402
from servo_env.model.signals import pack_input  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def x64(request):
    """float64 for this module (the twin's default), with a compile cache; restored after."""
    before = jax.config.read("jax_enable_x64")
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_compilation_cache_dir", str(request.config.cache.mkdir("jax")))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    yield
    jax.config.update("jax_enable_x64", before)


def _random_plants(n, rng):
    """Parameter and input rows of every branch, and states around them."""
    prm = pack_params(
        n,
        config=rng.choice(["conventional", "new"], n),
        x0=rng.uniform(0.05, 1.5, n),
        p_r=rng.uniform(0.0, 0.5, n),
        t_dcv=np.where(rng.random(n) < 0.5, 0.0, 1.1),
        cavitation=rng.random(n) < 0.5,
        eps=None,
    )
    prm[rng.random(n) < 0.3, P_EPS_INV] = 2.0  # eps = 0.5: the velocity loop closed
    inp = pack_input(
        n,
        kind=rng.choice([0.0, 1.0, 2.0], n),  # SINE, SQUARE, CONST
        v_off=rng.uniform(-0.3, 0.3, n),
        v_amp=rng.uniform(0.0, 0.3, n),
        w=rng.uniform(0.1, 3.0, n),
        phase=rng.uniform(0, 6.3, n),
        off_rate=rng.normal(0, 0.01, n),
        amp_rate=rng.normal(0, 0.01, n),
        t_ref=rng.uniform(-5, 5, n),
    )
    y = np.column_stack(
        [
            rng.uniform(-1.0, 1.0, n),
            rng.uniform(-0.3, 1.1, n),
            rng.uniform(-0.3, 1.1, n),
            rng.uniform(-0.6, 0.6, n) * np.where(rng.random(n) < 0.2, 1e-3, 1.0),
        ]
    )
    return prm, inp, y, rng.uniform(-10, 10, n), np.where(rng.random(n) < 0.5, 1.0, -1.0)


def test_rhs_matches_numba():
    """Both right-hand sides, 4,000 random points over every branch: within 1e-12 (relative)."""
    rng = np.random.default_rng(1)
    prm, inp, y, t, route = _random_plants(4000, rng)
    ref = equations.rhs_batch(t, y, prm, inp, route)
    got = np.asarray(jax.vmap(rhs)(t, y, prm, inp, route))
    assert got.shape == (4000, N_STATE)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_spline_matches_atlas_lookup():
    """``A`` and ``B`` of the JAX spline are the compiled lookup's, inside and outside the grid."""
    from servo_env.atlas.atlas import random_points
    from servo_env.atlas.grid import QUERY_ARGS
    from servo_env.atlas.lookup import AtlasLookup
    from servo_env.atlas.source import resolve_atlas
    from servo_env.jax.spline import JaxAtlasLookup

    lookup = AtlasLookup(resolve_atlas(None))
    twin = JaxAtlasLookup(lookup)
    pts = random_points(lookup.atlas, 200, np.random.default_rng(2))
    args = [np.asarray(pts[k], float) for k in QUERY_ARGS]
    # beyond every face of the grid: clipped, as AtlasLookup clips
    args = [
        np.concatenate([a, a[:6] * f]) for a, f in zip(args, (0.1, 3, 0.5, 2, 3, 0.2), strict=True)
    ]
    ref = lookup(*args)
    a, b = jax.jit(jax.vmap(lambda *q: twin(twin.arrays(jnp.float64), *q)))(*args)
    np.testing.assert_allclose(np.asarray(a), ref[:, 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(b), ref[:, 1], rtol=0, atol=1e-9)


@pytest.mark.slow
def test_integrator_takes_the_kernels_steps():
    """Three intervals of 12 plants, the DCV delay and the vacuum floor on among them.

    The twin accepts and rejects the numba kernel's steps, one for one, and its samples
    agree within 1e-10 (rounding, not the integrator's error, which is ~rtol = 1e-6).
    """
    from servo_env.jax.integrator import simulate
    from servo_env.model.equilibrium import equilibrium
    from servo_env.model.integrator import PlantState
    from servo_env.model.integrator import simulate as numba_simulate

    rng = np.random.default_rng(3)
    n = 12
    prm = pack_params(
        n,
        x0=rng.uniform(0.1, 1.0, n),
        p_r=rng.uniform(0.0, 0.4, n),
        t_dcv=np.where(np.arange(n) % 3 == 0, 1.1, 0.0),
        cavitation=np.arange(n) % 4 == 1,
    )
    # the env's regime: sine commands that stay positive (v_off 0.1-0.3, v_amp / v_off
    # 0.25-0.7, the atlas's grid); a square edge or a zero crossing makes the step
    # sequence hinge on the last bit of the command (docs/jax.md)
    v_off = rng.uniform(0.1, 0.3, n)
    inp = pack_input(
        n, v_off=v_off, v_amp=v_off * rng.uniform(0.25, 0.7, n), w=rng.uniform(0.2, 1.0, n)
    )
    st = PlantState(equilibrium(prm, v_off), t=0.0)  # at rest, as a reset starts
    y, aux, t = jnp.asarray(st.y), jnp.asarray(st.aux), jnp.asarray(st.t)
    step = jax.jit(
        jax.vmap(
            lambda y, a, t, p, i: simulate(
                y, a, t, 13.87, 16, p, i, rtol=1e-6, atol=1e-8, switching=True
            )
        )
    )
    for _ in range(3):
        stats = np.zeros((n, 3), np.int64)
        ref = numba_simulate(st, prm, inp, 13.87, 16, rtol=1e-6, atol=1e-8, stats=stats)
        y, aux, samples, code, acc, rej = step(y, aux, t, jnp.asarray(prm), jnp.asarray(inp))
        t = t + 13.87
        assert np.all(np.asarray(code) == 0)
        np.testing.assert_array_equal(np.asarray(acc), stats[:, 1])
        np.testing.assert_array_equal(np.asarray(rej), stats[:, 2])
        np.testing.assert_allclose(np.asarray(samples), ref, rtol=0, atol=1e-10)
        np.testing.assert_allclose(np.asarray(aux), st.aux, rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_equilibrium_matches_numba():
    """The reset's fixed point, Newton's failures (the null region) and their fallback included."""
    from servo_env.jax.equilibrium import equilibrium
    from servo_env.model.equilibrium import equilibrium as numba_equilibrium

    rng = np.random.default_rng(4)
    n = 64
    prm = pack_params(
        n, x0=np.exp(rng.uniform(np.log(0.05), np.log(1.5), n)), p_r=rng.uniform(0, 0.5, n)
    )
    i = rng.uniform(0.0, 0.45, n)
    i[:4] = [0.0, 1e-4, -0.01, 0.45]
    ref = numba_equilibrium(prm, i, on_failure="closed_form")
    got = np.asarray(jax.jit(jax.vmap(equilibrium))(jnp.asarray(prm), jnp.asarray(i)))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10)


@pytest.mark.slow
def test_episodes_agree_with_the_numba_env():
    """Eight whole episodes: 2 test scenarios x {ideal, realistic} x {zone-oracle, random}.

    Rewards agree within 1e-6 a step and 1e-4 an episode, zone margins within 0.003 dB.
    Observations agree within 1e-6 wherever the two integrators take the same steps, at
    99 % of the steps at least.  In a stiff interval (a random jump of the set-points)
    rounding can flip one accept/reject decision, and a sample then differs by the dense
    output's error for a step or a few; 1e-3 bounds every step
    (``bench/results/jax_agreement.json``: the 48 test scenarios' figures).
    """
    from agents.common.scenario_sets import load

    scen, groups = load("test")
    pick = [scen[groups.index("nominal")], scen[groups.index("drift")]]
    fig = agreement(pick, 200, COMBOS)
    assert fig["episodes"] == 8
    assert fig["failed"] == 0
    assert fig["reward"] <= 1e-6
    assert fig["episode_reward"] <= 1e-4
    assert fig["margin"] <= 0.003
    assert fig["obs_within_1e-6"] >= 0.99
    assert fig["obs"] <= 1e-3


def test_make_refuses_bad_options():
    """Each refusal names the argument; float64 without JAX's 64-bit mode is one."""
    with pytest.raises(ValueError, match="env_id"):
        sj.make("ServoTuning-v0")
    with pytest.raises(ValueError, match="dtype"):
        sj.make(dtype="float16")
    with pytest.raises(ValueError, match="n_scenarios"):
        sj.make(n_scenarios=0)
    with pytest.raises(ValueError, match="unknown argument"):
        sj.make(horizn=3)
    with pytest.raises(ValueError, match="rate_limits"):
        sj.make(rate_limits=(0.0, 1.0))
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(ValueError, match="jax_enable_x64"):
            sj.make()
    finally:
        jax.config.update("jax_enable_x64", True)


def test_settings_share_one_compiled_program():
    """The ideal and realistic envs are statically equal (one jit cache entry); horizons differ."""
    ideal, p_ideal = sj.make(n_scenarios=2)
    real, p_real = sj.make(n_scenarios=2, sensors="rig", rate_limits=(0.5, 0.2), relief_sag=0.06)
    other, _ = sj.make(n_scenarios=2, horizon=50)
    assert ideal == real
    assert hash(ideal) == hash(real)
    assert ideal != other
    assert bool(p_real.rate_limited)
    assert not bool(p_ideal.rate_limited)
    assert float(p_real.ripple) > 0
    assert float(p_ideal.ripple) == 0


@pytest.mark.slow
def test_gymnax_loop_in_float32():
    """``reset_env`` and the auto-resetting ``step``, vmapped and jitted, in float32.

    Four envs of a 3-step horizon, rig sensors: every array is float32 and finite, the
    observations lie in ``observation_space``, the rewards in the reward's range, the
    episodes end at step 3 and the step after starts a new one (step 0 again).
    """
    env, params = sj.make(horizon=3, n_scenarios=4, sensors="rig", dtype="float32")
    keys = jax.random.split(jax.random.key(0), 4)
    obs, state = jax.jit(jax.vmap(env.reset_env, in_axes=(0, None)))(keys, params)
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    space = env.observation_space(params)
    lo, hi = env.core.reward_fn.reward_range
    assert obs.dtype == jnp.float32
    dones, steps = [], []
    for k in range(4):
        acts = jax.vmap(env.action_space(params).sample)(jax.random.split(jax.random.key(k), 4))
        obs, state, reward, done, info = step(
            jax.random.split(jax.random.key(10 + k), 4), state, acts, params
        )
        assert obs.dtype == jnp.float32
        assert reward.dtype == jnp.float32
        assert np.all(np.isfinite(np.asarray(obs)))
        assert np.all(np.isfinite(np.asarray(reward)))
        assert all(bool(space.contains(o)) for o in obs)
        assert np.all((np.asarray(reward) >= lo) & (np.asarray(reward) <= hi))
        assert not np.any(np.asarray(info["integration_failed"]))
        dones.append(np.asarray(done))
        steps.append(np.asarray(state.k))
    np.testing.assert_array_equal(np.stack(dones)[:, 0], [False, False, True, False])
    np.testing.assert_array_equal(np.stack(steps)[:, 0], [1, 2, 0, 1])
