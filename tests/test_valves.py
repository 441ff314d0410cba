"""The valves' on-line identification (``agents.baselines.valves``) and ``zone-mpc-valves``."""

import numpy as np
import pytest
from benchmark_helpers import REALISTIC

from agents.baselines.receding import ZoneMPCController
from agents.baselines.valves import ValveIdentifier
from agents.benchmark.policy_specs import make_policy
from agents.benchmark.rollout import make_eval_env, run_policy
from agents.common import scenario_sets
from servo_env.envs.interface import info_calibrations, info_conditions, interface_of

KNOWN = {"x0_calibration": (0.08, 0.08), "p_r_calibration": (-0.05, -0.05)}  # k = 1.08, 0.95


@pytest.fixture(scope="module")
def scen():
    return scenario_sets.load("test")[0][:4]


def identify(scen, env_kwargs, steps, seed=0):
    """The identifier fed the true condition along a random-walk tuning; ``k`` per step."""
    venv = make_eval_env(scen, 200, env_kwargs)
    venv.seed(2026)
    obs = venv.reset()
    iface = interface_of(venv)
    vid = ValveIdentifier(
        len(scen), iface.observations, iface.actions, iface.dt_star, iface.atlas.params()
    )
    cond = info_conditions(venv.reset_infos)
    truth = info_calibrations(venv.reset_infos)
    vid.update(obs, cond[:, 3], cond[:, 1])
    rng = np.random.default_rng(seed)
    a = np.zeros((len(scen), 2), np.float32)
    ks = []
    for t in range(steps):
        if t % 10 == 0:
            a = np.clip(rng.normal(0.0, 0.3, a.shape), -1, 1).astype(np.float32)
        obs, _, _, infos = venv.step(a)
        cond = info_conditions(infos)
        ks.append(vid.update(obs, cond[:, 3], cond[:, 1]).copy())
    return np.array(ks), truth


@pytest.mark.parametrize("setting", ["ideal", "realistic"])
def test_the_identifier_converges_on_a_plant_of_known_valves(scen, setting):
    """Factors 1.08 and 0.95.  Ideal sensors: within 0.001 after 10 steps (1 s); the rig's
    (noise, ripple, rate limits, sag): within 0.03 after 20 steps, 0.01 after 60 (measured
    0.017 and 0.008 on these four episodes), from 0.15 at the start."""
    kw = {"plant_spread": KNOWN, **(REALISTIC if setting == "realistic" else {})}
    ks, truth = identify(scen, kw, 60)
    assert truth == pytest.approx(np.array([[1.08, 0.95]] * len(scen)))
    err = np.abs(ks - truth[None]).max(axis=2)
    if setting == "ideal":
        assert err[10:].max() < 1e-3
    else:
        assert err[20:].max() < 0.03
        assert err[-1].max() < 0.01
    # and it starts at the dials' word: far off before the data come in
    assert err[0].max() > 0.03


def test_on_the_plant_of_the_model_it_finds_the_dials(scen):
    zero = {"x0_calibration": (0, 0), "p_r_calibration": (0, 0)}
    ks, truth = identify(scen, {"plant_spread": zero}, 30)
    assert truth == pytest.approx(1.0)
    assert np.abs(ks[10:] - 1.0).max() < 0.005


def test_zone_mpc_valves_recovers_what_the_wrong_model_costs(scen):
    """On a plant of known valves, zone-mpc (the model's dials) loses margin that
    zone-mpc-valves (the same plan at the identified openings) wins back."""
    kw = {"plant_spread": {"x0_calibration": (-0.1, -0.1), "p_r_calibration": (0.06, 0.06)}}
    got = {}
    for name in ("zone-mpc", "zone-mpc-valves"):
        venv = make_eval_env(scen, 40, kw)
        pol = make_policy(name, venv)
        rec = run_policy(pol, venv, 40)
        got[name] = rec["reward"].sum(axis=1)
    assert isinstance(pol, ZoneMPCController)
    assert pol.valves
    assert np.abs(rec["est_k_x"][:, -1] - 0.9).max() < 0.01  # the evaluation records it
    assert (got["zone-mpc-valves"] > got["zone-mpc"]).all(), got


def test_known_valves_plan_at_the_plants_own_factors(scen):
    """``valves="known"`` reads the true factors (privileged) and plans at them: on a
    plant of known valves it records them exactly, and earns at least what the
    identified factors earn while the identification converges."""
    kw = {"plant_spread": {"x0_calibration": (-0.1, -0.1), "p_r_calibration": (0.06, 0.06)}}
    got = {}
    for valves in (True, "known"):
        venv = make_eval_env(scen, 12, kw)
        pol = ZoneMPCController(venv, valves=valves)
        rec = run_policy(pol, venv, 12)
        got[valves] = rec["reward"][:, :3].sum(axis=1)  # the identification's first steps
    np.testing.assert_array_equal(pol.last_estimate["k_x"], 0.9)
    np.testing.assert_allclose(pol.last_estimate["k_p"], 1.06)
    assert got["known"].sum() > got[True].sum(), got
    venv = make_eval_env(scen, 10, {})  # no spread: no factors to know
    pol = ZoneMPCController(venv, valves="known")
    obs = venv.reset()
    pol.observe_infos(venv.reset_infos)
    with pytest.raises(RuntimeError, match="valves='known' needs observe_infos"):
        pol.predict(obs, episode_start=np.ones(len(scen), bool))


def test_bad_arguments_are_refused(scen):
    venv = make_eval_env(scen, 10, {})
    with pytest.raises(ValueError, match="valves must be True, False or 'known'"):
        ZoneMPCController(venv, oracle=True, valves=True)
    with pytest.raises(ValueError, match="valves must be True, False or 'known'"):
        ZoneMPCController(venv, valves="yes")
    iface = interface_of(venv)
    with pytest.raises(ValueError, match="prior must be a number > 0"):
        ValveIdentifier(4, iface.observations, iface.actions, iface.dt_star, prior=0.0)
    vid = ValveIdentifier(4, iface.observations, iface.actions, iface.dt_star)
    with pytest.raises(ValueError, match=r"obs must have shape \(4, 66\)"):
        vid.update(np.zeros((3, 66)), np.full(3, 45.0), np.full(3, 0.1))
