"""The on-line computer: condition identification, the per-step tuning search, zone-adaptive."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BSpline

from agents.baselines.controllers import ZoneAdaptiveController, ZoneTableController
from agents.baselines.identification import ConditionIdentifier, temperature_from_ratio
from agents.baselines.search import TuningSearch
from servo_env.atlas.atlas import random_points
from servo_env.atlas.lookup import AtlasLookup
from servo_env.envs.interface import OMEGA_H, ObservationLayout
from servo_env.envs.sb3 import ServoTuningVecEnv
from servo_env.model.oil import viscosity_ratio
from servo_env.scenarios.scenario import Scenario


def test_temperature_inverts_the_viscosity_law():
    T = np.array([30.0, 37.5, 45.0, 52.2, 60.0])
    np.testing.assert_allclose(temperature_from_ratio(viscosity_ratio(T)), T, atol=1e-9)
    # Outside the range: clipped onto it.
    assert temperature_from_ratio(viscosity_ratio(80.0)) == pytest.approx(60.0)


def test_search_is_the_atlas_interpolant_and_at_least_the_dense_search(atlas):
    """Without refinement the search is the exhaustive argmax over its 48 x 26 candidates,
    evaluated by the env's compiled lookup (to 1e-12 dB); the local refinement only
    improves it (measured on 480 random conditions: mean +0.015, at most +0.074 dB); the
    margin it reports is Atlas.margin at the tuning it returns."""
    pts = random_points(atlas, 200, np.random.default_rng(1))
    cond = [pts[k] for k in ("v_off", "v_amp", "t_l", "temperature")]
    search = TuningSearch(atlas, rounds=0)
    cx, cp = search.candidates()
    lookup = AtlasLookup(atlas)
    shape = (len(cond[0]), len(cx))
    ab = lookup(
        *(
            np.broadcast_to(v, shape).ravel()
            for v in (cx[None], cp[None], *(c[:, None] for c in cond))
        )
    )
    dense = np.minimum(ab[:, 0], ab[:, 1]).reshape(shape).max(axis=1)
    _, _, same = search(*cond)
    np.testing.assert_allclose(same, dense, atol=1e-12)
    x0, pr, m = TuningSearch(atlas)(*cond)
    assert np.all(m >= dense - 1e-12)
    assert (m - dense).max() > 0.01
    np.testing.assert_allclose(atlas.margin(x0, pr, *cond), m, atol=1e-12)


def _run(conds, steps, sensors=None, tuning=(0.379, 0.1)):
    scen = [
        Scenario.constant(v_off=a, v_amp=b, t_l=c, temperature=t, w=w) for a, b, c, t, w in conds
    ]
    env = ServoTuningVecEnv(
        num_envs=len(scen), scenarios=scen, sensors=sensors, initial_tuning=tuning
    )
    env.seed(0)
    env.set_options([{"scenario": i} for i in range(len(scen))])
    obs = env.reset()
    cfg = env.config
    ident = ConditionIdentifier(
        len(scen), ObservationLayout.from_config(cfg), OMEGA_H * cfg.control_interval
    )
    ident.reset(np.ones(len(scen), bool))
    for _ in range(steps):
        obs, _, _, infos = env.step(np.zeros((len(scen), 2), np.float32))
        est = ident.update(obs)
    return est, ident, infos


CONDS = [
    (0.15, 0.10, 0.058, 45.0, 0.5),
    (0.25, 0.10, 0.15, 33.0, 0.3),
    (0.12, 0.08, 0.0, 58.0, 0.9),
    (0.20, 0.13, 0.2, 40.0, 0.25),
]


@pytest.mark.parametrize("sensors", [None, "rig"])
def test_identifier_reads_load_and_oil_of_steady_scenarios(sensors):
    """Steady conditions, 8 intervals: offset and amplitude to 0.005, load to 0.02 (the
    nominal-damping estimator's errors under drifted oil are 0.02-0.06), oil temperature
    to 1.5 degC with ideal sensors and 5 degC with the rig's (tachometer ripple and noise;
    measured 0.05-4.2 degC, the worst at 58 degC, where a 17 % error in gamma -- 0.60 vs
    0.70 of nominal -- is only 4 degC: hot oil's viscosity is flat in T)."""
    est, _, infos = _run(CONDS, 8, sensors)
    true = {
        k: np.array([i["condition"][k] for i in infos])
        for k in ("v_off", "v_amp", "t_l", "temperature")
    }
    np.testing.assert_allclose(est["v_off"], true["v_off"], atol=0.005)
    np.testing.assert_allclose(est["v_amp"], true["v_amp"], atol=0.005)
    np.testing.assert_allclose(est["t_l"], true["t_l"], atol=0.02)
    np.testing.assert_allclose(
        est["temperature"], true["temperature"], atol=1.5 if sensors is None else 5.0
    )


def test_leakage_cross_check_agrees_with_the_damping():
    """The inlet chamber's leakage (through the core's rhs) names the same oil temperature
    as the motor's damping, within 4 degC, with ideal sensors."""
    est, ident, infos = _run(CONDS, 8)
    lk = ident.leakage_scale(
        [i["tuning"]["x0"] for i in infos], [i["tuning"]["p_r"] for i in infos]
    )
    true = np.array([i["condition"]["temperature"] for i in infos])
    np.testing.assert_allclose(lk["temperature"], true, atol=4.0)
    np.testing.assert_allclose(lk["temperature"], est["temperature"], atol=4.0)


def test_zone_adaptive_tracks_the_oracle_on_drifted_oil(atlas):
    """At 33 and 58 degC (where the nominal-plant table is blind to the oil), zone-adaptive
    chooses within 0.05 dB of the oracle's margin once its window is full."""
    conds = [(0.15, 0.10, 0.058, 33.0, 0.5), (0.2, 0.1, 0.1, 58.0, 0.4)]
    margins = {}
    for name in ("adaptive", "oracle"):
        scen = [
            Scenario.constant(v_off=a, v_amp=b, t_l=c, temperature=t, w=w)
            for a, b, c, t, w in conds
        ]
        env = ServoTuningVecEnv(num_envs=2, scenarios=scen, initial_tuning="nominal")
        env.seed(0)
        env.set_options([{"scenario": 0}, {"scenario": 1}])
        pol = (
            ZoneAdaptiveController(env)
            if name == "adaptive"
            else ZoneTableController(env, oracle=True)
        )
        obs = env.reset()
        if name == "oracle":
            pol.observe_infos(env.reset_infos)
        starts = np.ones(2, bool)
        for _ in range(10):
            act, _ = pol.predict(obs, episode_start=starts)
            starts[:] = False
            obs, _, _, infos = env.step(act)
            if name == "oracle":
                pol.observe_infos(infos)
        margins[name] = np.array([i["zone_margin_db"] for i in infos])
    assert np.all(margins["adaptive"] > margins["oracle"] - 0.05), margins


def test_every_evaluator_of_the_atlas_interpolant_agrees(atlas):
    """Atlas.query (scipy), the env's compiled lookup (numba), the oracle's slices
    (design matrices) and the student's torch margin evaluate one interpolant
    (Atlas.interpolant): at 500 random points they agree to 1e-9 dB on both components."""
    import torch

    from agents.baselines.search import margin_torch

    pts = random_points(atlas, 500, np.random.default_rng(7))
    args = [pts[k] for k in ("x0", "p_r", "v_off", "v_amp", "t_l", "temperature")]
    q = atlas.query(*args)
    ref = np.stack([q["gain_advantage"], q["peak_margin"]], axis=1)
    fast = AtlasLookup(atlas)
    assert fast.fast
    search = TuningSearch(atlas)
    s = search.slices(*args[2:])
    bx = np.stack(
        [BSpline.design_matrix([v], search.t[0], search.k[0]).toarray()[0] for v in np.log(args[0])]
    )
    bp = np.stack(
        [BSpline.design_matrix([v], search.t[1], search.k[1]).toarray()[0] for v in args[1]]
    )
    sliced = np.einsum("ni,nfij,nj->nf", bx, s, bp)
    a, b = margin_torch(
        search, torch.as_tensor(s), torch.as_tensor(np.log(args[0])), torch.as_tensor(args[1])
    )
    for got in (fast(*args), sliced, torch.stack([a, b], dim=1).numpy()):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
