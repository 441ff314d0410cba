"""The plant spread (``plant_spread=``): valves that are not their dials, drawn per episode."""

import numpy as np
import pytest
from benchmark_helpers import REALISTIC, started

from agents.benchmark.policy_specs import make_policy
from agents.benchmark.rollout import make_eval_env, run_policy
from agents.common import scenario_sets
from servo_env.envs.interface import info_calibrations, info_conditions
from servo_env.envs.single import ServoTuningEnv
from servo_env.envs.spread import VALVE_TRAVEL, PlantSpread, make_spread, openings
from servo_env.envs.tracking.envs import ServoTrackingEnv
from servo_env.envs.vector import ServoTuningVectorEnv

RIG = PlantSpread()


def run(env, actions, seed=5):
    """Reset with ``seed`` and step ``actions``; the observations, rewards and infos."""
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    for a in actions:
        obs, r, _, _, info = env.step(a)
        out.append((obs, r, info))
    return out


ACTIONS = np.random.default_rng(3).uniform(-1, 1, (6, 2))


def test_a_zero_spread_is_the_plant_of_the_model_bit_for_bit(atlas_path):
    """A spread of width 0 draws factors of exactly 1: the same bits as no spread, so the
    spread's fourth seed stream leaves the scenario, start and noise streams alone."""
    kw = {"atlas": atlas_path, **REALISTIC}
    plain = run(ServoTuningEnv(**kw), ACTIONS)
    zero = {"x0_calibration": (0.0, 0.0), "p_r_calibration": (0.0, 0.0)}
    spread = run(ServoTuningEnv(plant_spread=zero, **kw), ACTIONS)
    for (o1, r1, i1), (o2, r2, i2) in zip(plain, spread, strict=True):
        assert np.array_equal(o1, o2)
        assert r1 == r2
        assert i1["condition"] == i2["condition"]
        assert i1["tuning"] == i2["tuning"]
        assert "plant" not in i1
        assert i2["plant"] == {"x0_calibration": 1.0, "p_r_calibration": 1.0}


def test_the_spread_moves_the_plant_and_the_reward_sees_the_true_openings(atlas_path):
    env = ServoTuningEnv(atlas=atlas_path, plant_spread="rig", relief_sag=0.06)
    steps = run(env, ACTIONS)
    plain = run(ServoTuningEnv(atlas=atlas_path, relief_sag=0.06), ACTIONS)
    k = np.array([steps[0][2]["plant"][c] for c in ("x0_calibration", "p_r_calibration")])
    assert np.all(np.abs(k - 1.0) <= [0.1, 0.06])
    assert np.all(k != 1.0)
    assert not np.array_equal(steps[-1][0], plain[-1][0])  # the plant is another one
    core = env._core
    for _, _r, info in steps[1:]:
        assert info["plant"] == steps[0][2]["plant"]  # one plant an episode
        t, c = info["tuning"], info["condition"]
        # the dial is what the tuner set; the valves open at the calibrated settings
        x_true = np.clip(t["x0"] * k[0], *VALVE_TRAVEL["x0"])
        p_true = np.clip(t["p_r"] * 0.94 * k[1], *VALVE_TRAVEL["p_r"])
        assert t["p_r_effective"] == pytest.approx(p_true, rel=1e-15)
        q = core.atlas.query(x_true, p_true, c["v_off"], c["v_amp"], c["t_l"], c["temperature"])
        assert info["zone_margin_db"] == pytest.approx(float(q["margin"]), abs=1e-9)
    # and the next episode draws another plant
    _, info = env.reset()
    assert info["plant"] != steps[0][2]["plant"]


def test_the_reward_at_the_true_plant_agrees_with_direct_computation(atlas_path):
    """The zone margin paid under a spread against the frequency response computed directly
    for the plant that ran, within the atlas's gate (``ATLAS_TOL_DB``)."""
    from servo_env.atlas.atlas import ATLAS_TOL_DB, Atlas
    from servo_env.atlas.verify import direct

    env = ServoTuningEnv(atlas=atlas_path, plant_spread={"x0_calibration": (0.15, 0.2)})
    pts = {k: [] for k in ("x0", "p_r", "v_off", "v_amp", "t_l", "temperature")}
    got = []
    for ep in range(3):
        _, info = env.reset(seed=40 + ep)
        k = info["plant"]["x0_calibration"]
        assert 1.15 <= k <= 1.2
        _, _, _, _, info = env.step(np.array([-0.2, -0.5]))
        for key in ("v_off", "v_amp", "t_l", "temperature"):
            pts[key].append(info["condition"][key])
        pts["x0"].append(info["tuning"]["x0"] * k)  # the opening, from the dial
        pts["p_r"].append(info["tuning"]["p_r_effective"])
        got.append(info["zone_margin_db"])
    d = direct(Atlas.load(atlas_path), {k: np.array(v) for k, v in pts.items()})
    assert np.abs(np.array(got) - d["margin"]).max() <= ATLAS_TOL_DB


def test_the_same_seed_gives_the_same_plant_alone_or_in_a_batch(atlas_path):
    single = ServoTuningEnv(atlas=atlas_path, plant_spread="rig")
    alone = run(single, ACTIONS[:3], seed=11)
    venv = ServoTuningVectorEnv(num_envs=3, atlas=atlas_path, plant_spread="rig")
    obs, info = venv.reset(seed=[4, 11, 7])
    assert info["plant"]["x0_calibration"][1] == alone[0][2]["plant"]["x0_calibration"]
    assert info["plant"]["p_r_calibration"][1] == alone[0][2]["plant"]["p_r_calibration"]
    assert info["plant"]["x0_calibration"][0] != info["plant"]["x0_calibration"][2]
    for a, (o, r, _) in zip(ACTIONS[:3], alone[1:], strict=True):
        obs, rew, *_ = venv.step(np.stack([a, a, a]))
        assert np.array_equal(obs[1], o)
        assert rew[1] == r


def test_the_draws_cover_the_ranges_uniformly():
    spread = make_spread({"x0_calibration": (-0.2, 0.1), "p_r_calibration": (0.0, 0.05)})
    rng = np.random.default_rng(0)
    k = np.array([spread.draw(rng) for _ in range(4000)]) - 1.0
    assert k[:, 0].min() >= -0.2
    assert k[:, 0].max() <= 0.1
    assert k[:, 1].min() >= 0.0
    assert k[:, 1].max() <= 0.05
    # uniform: mean at the centre, standard deviation width / sqrt(12) (4000 draws: ~1 %)
    assert k[:, 0].mean() == pytest.approx(-0.05, abs=0.005)
    assert k[:, 0].std() == pytest.approx(0.3 / np.sqrt(12), rel=0.03)


def test_openings_clip_at_the_valves_travel():
    x, p = openings(np.array([1.45, 0.2]), np.array([0.49, 0.1]), np.array([[1.1, 1.06]] * 2))
    assert x.tolist() == pytest.approx([1.5, 0.22])
    assert p.tolist() == pytest.approx([0.5, 0.106])


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ("loose", "plant_spread must be None, 'rig'"),
        ({"alpha": (0.0, 0.1)}, "plant_spread's keys"),
        ({"x0_calibration": (0.1, -0.1)}, r"plant_spread.x0_calibration must be .* lo <= hi"),
        ({"p_r_calibration": (-0.6, 0.0)}, r"-0.5 <= lo <= hi <= 0.5"),
        ({"x0_calibration": (0.0, float("nan"))}, "plant_spread.x0_calibration"),
    ],
)
def test_a_bad_spread_is_refused_by_name(atlas_path, bad, match):
    with pytest.raises(ValueError, match=match):
        ServoTuningEnv(atlas=atlas_path, plant_spread=bad)


def test_the_tracking_env_runs_the_spread_plant():
    plain = run(ServoTrackingEnv(), ACTIONS[:3])
    spread = run(ServoTrackingEnv(plant_spread="rig"), ACTIONS[:3])
    assert "plant" in spread[0][2]
    assert "plant" not in plain[0][2]
    assert not np.array_equal(plain[-1][0], spread[-1][0])
    assert plain[-1][2]["condition"] == spread[-1][2]["condition"]  # the same scenario


def test_the_oracles_and_the_planner_stay_bounds_under_the_spread():
    """Privileged tuners read the valves' calibration: the greedy oracle lands its true
    openings on its targets, and the planner earns what it planned and beats every
    tuner of the nominal model on every episode."""
    scen = scenario_sets.load("test")[0][:4]
    kw = {"plant_spread": "rig"}
    earned = {}
    for name in ("zone-adaptive", "zone-mpc", "zone-oracle", "zone-planner"):
        venv = make_eval_env(scen, 60, kw)
        pol = make_policy(name, venv)
        earned[name] = run_policy(pol, venv, 60)["reward"].sum(axis=1)
    # what it planned at the true openings is what the env paid (float32 rewards)
    planned = np.array([p.value for p in pol.plans])
    assert np.abs(planned - earned["zone-planner"]).max() < 1e-4
    for name in ("zone-adaptive", "zone-mpc", "zone-oracle"):
        assert (earned["zone-planner"] >= earned[name] - 1e-6).all(), name
    # the oracle knows the valves: far ahead of the nominal model's best tuner here
    assert earned["zone-oracle"].mean() > earned["zone-mpc"].mean() + 3.0


def test_the_oracle_sets_the_dials_that_open_the_valves_at_its_targets():
    scen = scenario_sets.load("test")[0][:3]
    venv = started(scen, {"plant_spread": "rig"})
    oracle = make_policy("zone-oracle", venv)
    infos = venv.reset_infos
    k = info_calibrations(infos)
    assert k is not None
    assert k.shape == (3, 2)
    acts = oracle.oracle_actions(infos)
    x_t, p_t, _ = oracle._search(*info_conditions(infos).T)
    _, _, _, infos = venv.step(acts)
    got = np.array([i["tuning"]["x0"] * i["plant"]["x0_calibration"] for i in infos])
    reach = x_t / k[:, 0] <= 1.5  # a target past the dial's end gets the end
    assert reach.any()
    assert not reach.all()
    assert got[reach] == pytest.approx(x_t[reach], rel=1e-5)  # float32 actions
    assert got[~reach] == pytest.approx(1.5 * k[~reach, 0], rel=1e-12)
    got_p = np.array([i["tuning"]["p_r_effective"] for i in infos])
    assert got_p == pytest.approx(p_t, abs=1e-6)


def test_the_jax_twin_refuses_a_spread():
    sj = pytest.importorskip("servo_env.jax")
    with pytest.raises(ValueError, match="plant_spread must be None"):
        sj.make("servo_env/ServoTuning-v1", plant_spread="rig", dtype="float32")
