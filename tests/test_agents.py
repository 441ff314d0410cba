"""Agents: zone table, condition estimator, controllers, the SB3 wrapper, train/evaluate."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import evaluate
import train
from agents.baselines.controllers import FixedTuning, ZoneTableController
from agents.baselines.search import TuningSearch
from agents.baselines.tables import ZoneTable
from agents.common import scenario_sets
from agents.learning.rl import LearnedPolicy
from servo_env.envs.sb3 import ServoTuningVecEnv
from servo_env.envs.single import ServoTuningEnv
from servo_env.scenarios.scenario import Scenario


@pytest.fixture(scope="module")
def table(atlas):
    return ZoneTable.build(atlas, n=5)


def _constant_env(conds, **kw):
    scen = [Scenario.constant(v_off=a, v_amp=b, t_l=c, temperature=t) for a, b, c, t in conds]
    env = ServoTuningVecEnv(num_envs=len(scen), scenarios=scen, **kw)
    env.seed(0)
    env.set_options([{"scenario": i} for i in range(len(scen))])
    return env


def test_best_tuning_is_the_best_candidate_and_in_the_zone(atlas):
    """At the thesis's standard condition the best tuning lies in the zone, and no
    candidate beats it."""
    search = TuningSearch(atlas, rounds=0)
    x0, pr, m = search(0.15, 0.1, 0.058, 45.0)
    cx, cp = search.candidates()
    all_m = atlas.margin(cx, cp, 0.15, 0.1, 0.058, 45.0)
    assert m[0] == pytest.approx(all_m.max())
    assert m[0] > 0.1
    assert atlas.margin(x0, pr, 0.15, 0.1, 0.058, 45.0)[0] == pytest.approx(m[0])


def test_table_lookup_and_round_trip(table, tmp_path):
    x0, pr = table.lookup(table.v_off[1], table.ratio[2] * table.v_off[1], table.t_l[3])
    assert x0 == pytest.approx(table.x0[1, 2, 3])
    assert pr == pytest.approx(table.p_r[1, 2, 3])
    table.save(tmp_path / "t.json")
    back = ZoneTable.load(tmp_path / "t.json")
    np.testing.assert_allclose(back.x0, table.x0)
    # The table's own tunings are in the zone wherever the zone exists.
    assert np.mean(table.margin > 0) > 0.8


def test_estimator_reads_condition_of_a_steady_scenario(table):
    """Constant input and load at the nominal oil: v_off, v_amp to 0.003, t_l to 0.01 once
    the window is full (4 intervals); a partial cycle in the window is what is left."""
    conds = [(0.15, 0.1, 0.0, 45.0), (0.25, 0.1, 0.116, 45.0), (0.12, 0.06, 0.2, 45.0)]
    env = _constant_env(conds)
    obs = env.reset()
    pol = ZoneTableController(env, table=table)
    starts = np.ones(len(conds), bool)
    for _ in range(8):
        act, _ = pol.predict(obs, episode_start=starts)
        starts[:] = False
        obs, _, _, _ = env.step(act)
    est = pol.last_estimate
    truth = np.array(conds)
    np.testing.assert_allclose(est["v_off"], truth[:, 0], atol=0.003)
    np.testing.assert_allclose(est["v_amp"], truth[:, 1], atol=0.003)
    np.testing.assert_allclose(est["t_l"], truth[:, 2], atol=0.01)


def test_controllers_on_single_and_vector_env(table):
    env = ServoTuningEnv()
    obs, _ = env.reset(seed=3)
    for pol in (FixedTuning(env), ZoneTableController(env, table=table)):
        a, _ = pol.predict(obs, episode_start=True)
        assert a.shape == (2,)
        assert np.all(np.abs(a) <= 1)
        assert env.action_space.contains(a)
    venv = ServoTuningVecEnv(num_envs=3)
    venv.seed(1)
    obs = venv.reset()
    a, _ = ZoneTableController(venv, table=table).predict(obs, episode_start=np.ones(3, bool))
    assert a.shape == (3, 2)


def test_fixed_tuning_applies_the_thesis_tuning():
    env = ServoTuningEnv()
    obs, _ = env.reset(seed=0)
    a, _ = FixedTuning(env).predict(obs)
    _, _, _, _, info = env.step(a)
    assert info["tuning"]["x0"] == pytest.approx(0.379, rel=1e-6)
    assert info["tuning"]["p_r"] == pytest.approx(0.1, abs=1e-6)


def test_oracle_needs_infos_and_stays_in_zone_on_a_steady_scenario():
    env = _constant_env([(0.15, 0.1, 0.058, 45.0), (0.2, 0.1, 0.116, 55.0)])
    obs = env.reset()
    oracle = ZoneTableController(env, oracle=True)
    with pytest.raises(RuntimeError, match="observe_infos"):
        oracle.predict(obs)
    oracle.observe_infos(env.reset_infos)
    margins = []
    for _ in range(5):
        act, _ = oracle.predict(obs)
        obs, _, _, infos = env.step(act)
        oracle.observe_infos(infos)
        margins.append([i["zone_margin_db"] for i in infos])
    assert np.min(margins) > 0


@pytest.mark.slow
def test_evaluate_end_to_end(tmp_path):
    """Every policy through one loop on the same episodes; tables and plots written."""
    scen, groups = scenario_sets.load("val")
    path = tmp_path / "two.json"
    from servo_env.scenarios.file import save_scenarios

    save_scenarios(path, [scen[0], scen[-1]], {"groups": [groups[0], groups[-1]]})
    out = tmp_path / "rep"
    evaluate.main(
        [
            "--policies",
            "conventional,fixed,zone-table,zone-oracle",
            "--scenarios",
            str(path),
            "--out",
            str(out),
            "--horizon",
            "30",
        ]
    )
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    by = {(r["policy"], r["group"]): r for r in rows}
    assert float(by[("conventional", "all")]["zone_margin_db"]) == 0.0
    # The oracle knows the condition: it is never worse than the fixed tuning.
    assert float(by[("zone-oracle", "all")]["zone_margin_db"]) >= float(
        by[("fixed", "all")]["zone_margin_db"]
    )
    for f in ("results.md", "traces.png", "tunings.png"):
        assert (out / f).stat().st_size > 1000
    assert "95 % CI" in (out / "results.md").read_text()


def test_scenario_sets_are_fixed_and_split():
    test, groups = scenario_sets.load("test")
    val, _ = scenario_sets.load("val")
    assert len(test) == 48
    assert groups.count("nominal") == groups.count("drift") == 24
    nominal = [s for s, g in zip(test, groups, strict=True) if g == "nominal"]
    assert all(min(s.temp_values) == max(s.temp_values) == 45.0 for s in nominal)
    assert {json.dumps(s.to_dict()) for s in test}.isdisjoint(
        {json.dumps(s.to_dict()) for s in val}
    )


def test_shipped_table_is_the_one_the_atlas_gives(atlas):
    """agents/data/zone_table.json is ZoneTable.build of the shipped atlas (not stale)."""
    from agents.baselines.tables import DEFAULT_TABLE

    shipped = ZoneTable.load(DEFAULT_TABLE)
    fresh = ZoneTable.build(atlas)
    np.testing.assert_allclose(shipped.x0, fresh.x0, rtol=1e-12)
    np.testing.assert_allclose(shipped.p_r, fresh.p_r, atol=1e-12)


@pytest.mark.slow
def test_recurrentppo_trains_and_runs_through_learned_policy(tmp_path):
    """RecurrentPPO (sb3-contrib) trains from its YAML and evaluates through the same
    wrapper, its LSTM state carried by predict (PPO and SAC: tests/test_tools.py)."""
    out = tmp_path / "rppo"
    train.main(
        [
            "--algo",
            "recurrentppo",
            "--timesteps",
            "512",
            "--n-envs",
            "2",
            "--out",
            str(out),
            "--eval-freq",
            "-1",
            "--checkpoint-freq",
            "-1",
            "--no-progress",
            "-params",
            "n_steps:64",
            "batch_size:64",
            "n_epochs:1",
        ]
    )
    pol = LearnedPolicy.load(out / "model.zip")
    raw = ServoTuningVecEnv(num_envs=2)
    raw.seed(0)
    env = pol.wrap(raw)
    obs, state, starts = env.reset(), None, np.ones(2, bool)
    for _ in range(5):
        act, state = pol.predict(obs, state=state, episode_start=starts)
        assert act.shape == (2, 2)
        assert np.all(np.abs(act) <= 1)
        obs, _, starts, _ = env.step(act)
    assert state is not None


def test_a_seed_batch_runs_each_seed_as_alone():
    """Two seeds of student-mpc in one batch give each seed's records of its own run."""
    from agents.benchmark.policy_specs import expand, make_policy, parse_spec
    from agents.benchmark.rollout import make_eval_env, run_policy
    from agents.benchmark.seed_batch import SeedBatch, seed_groups
    from agents.common import scenario_sets

    scen = scenario_sets.load("test")[0][:3]
    specs = [parse_spec(item) for item in expand("student-mpc")[:2]]
    for sp in specs:
        make_policy(sp, None)  # loaded at the door, as evaluate does
    assert [len(g) for g in seed_groups(specs)] == [2]
    # 5 steps of 10-step episodes: what follows an episode's end is no episode's record
    envs = [make_eval_env(scen, 10) for _ in specs]
    alone = [run_policy(make_policy(sp, v), v, 5) for sp, v in zip(specs, envs, strict=True)]
    venv = make_eval_env(scen * 2, 10)
    both = run_policy(SeedBatch([sp.policy for sp in specs], 3), venv, 5, episodes=3)
    for j, rec in enumerate(alone):
        for k, v in rec.items():
            np.testing.assert_array_equal(both[k][3 * j : 3 * (j + 1)], v, err_msg=k)
    # seeds with VecNormalize statistics of their own run one by one
    ppo = [parse_spec(item) for item in expand("ppo")[:2]]
    for sp in ppo:
        make_policy(sp, None)
    assert [len(g) for g in seed_groups(ppo)] == [1, 1]
