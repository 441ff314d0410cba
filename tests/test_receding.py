"""zone-mpc / zone-oracle-mpc: the receding-horizon plan, causal and bounded by the planner."""

import numpy as np
import pytest
from benchmark_helpers import REALISTIC, started

from agents.baselines.controllers import ZoneAdaptiveController
from agents.baselines.planner import ZonePlanner
from agents.baselines.receding import RecedingPlanner, ZoneMPCController
from agents.benchmark.policy_specs import make_policy
from agents.benchmark.rollout import make_eval_env, run_policy
from agents.common import scenario_sets
from agents.common.registry import IDENTIFICATION
from agents.learning import imitation, teachers
from servo_env.envs.interface import interface_of
from servo_env.envs.reward import ZoneMarginReward
from servo_env.envs.sb3 import ServoTuningVecEnv


@pytest.fixture(scope="module")
def test_set():
    return scenario_sets.load("test")


def conditions(infos):
    keys = ("v_off", "v_amp", "t_l", "temperature")
    return np.array([[i["condition"][k] for k in keys] for i in infos])


def test_without_limits_or_travel_it_takes_at_least_the_greedy_best(test_set):
    """No rate limit, no travel weight: the steps decouple, and the first step of the plan
    is at least as good at the condition as the greedy oracle's tuning (one of its states)."""
    scen = test_set[0][:8]
    venv = started(scen, {"reward": ZoneMarginReward(travel_weight=0.0)})
    iface = interface_of(venv)
    planner = ZonePlanner(iface)
    rec = RecedingPlanner(planner, horizon=3)
    _, _, _, infos = venv.step(np.zeros((8, 2)))
    cond = conditions(infos)
    core = venv.core
    acts = rec.actions(cond, np.stack([core.x0, core.pr], 1), core.u)
    s = planner.search.slices(*cond.T)
    *_, best = planner.search.best(s)
    sag = iface.actions.sag_factor(cond[:, 1])
    got = planner.search.at(s, iface.actions.x0(acts[:, 0]), iface.actions.p_r(acts[:, 1]) * sag)
    margin = np.minimum(got[:, 0], got[:, 1])
    # the greedy state is the oracle's float32 action (as the env receives it): ~1e-8 dB
    assert (margin >= best - 1e-6).all()
    # a free grid's state beats the oracle's search somewhere (its ridge points: planner docs)
    assert (margin > best + 1e-6).any()


@pytest.mark.parametrize("setting", ["ideal", "realistic"])
def test_it_is_causal_bounded_by_the_planner_and_above_the_greedy_oracle(test_set, setting):
    scen = test_set[0][:6]
    kw = REALISTIC if setting == "realistic" else {}
    earned = {}
    for name in ("zone-oracle", "zone-oracle-mpc", "zone-mpc", "greedy", "zone-planner"):
        venv = make_eval_env(scen, 200, kw)
        # greedy: zone-mpc's identification, the atlas's best tuning at it
        pol = (
            ZoneAdaptiveController(venv, restart=True, **IDENTIFICATION)
            if name == "greedy"
            else make_policy(name, venv)
        )
        earned[name] = run_policy(pol, venv, 200)["reward"].sum(axis=1)
    for name in ("zone-oracle-mpc", "zone-mpc"):
        assert (earned[name] <= earned["zone-planner"] + 1e-4).all()
    # rate-aware planning pays where the valves are motorised: about 25 reward an episode
    # (6 episodes measured: zone-oracle-mpc 11.9 against zone-oracle -13.1 over 12)
    gain = (earned["zone-oracle-mpc"] - earned["zone-oracle"]).mean()
    assert gain > (10.0 if setting == "realistic" else 0.3)
    # and the causal one beats the greedy one of the same identification
    assert (earned["zone-mpc"] - earned["greedy"]).mean() > 0.3


def test_it_identifies_unless_it_is_the_oracle():
    venv = ServoTuningVecEnv(num_envs=2, **REALISTIC)
    venv.seed(3)
    obs = venv.reset()
    mpc = ZoneMPCController(venv)
    act, _ = mpc.predict(obs, episode_start=np.ones(2, bool))
    assert act.shape == (2, 2)
    assert np.isfinite(act).all()
    assert (np.abs(act) <= 1).all()
    assert set(mpc.last_estimate) == {"v_off", "v_amp", "t_l", "temperature"}
    oracle = ZoneMPCController(venv, oracle=True)
    with pytest.raises(RuntimeError, match="observe_infos"):
        oracle.predict(obs)
    with pytest.raises(RuntimeError, match="oracle=True"):
        mpc.oracle_actions(venv.reset_infos)
    # the true condition's plan never leaves the reachable box
    a = oracle.oracle_actions(venv.reset_infos)
    core = venv.core
    x0, pr, _ = core.actions.reach(a, core.x0, core.pr, interface_of(venv).step_limits)
    np.testing.assert_allclose(core.actions.x0(a[:, 0]), x0, rtol=1e-9)
    np.testing.assert_allclose(core.actions.p_r(a[:, 1]), pr, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("h", [0, -2, 1.5, "8"])
def test_a_bad_horizon_is_refused_by_name(h):
    venv = ServoTuningVecEnv(num_envs=1)
    with pytest.raises(ValueError, match="horizon must be an integer >= 1"):
        ZoneMPCController(venv, horizon=h)


def test_the_imitation_target_of_a_residual_student_applies_the_teacher():
    """Under the wrapper the student fits corrections: base + scale y is the teacher's."""
    from stable_baselines3 import PPO

    from agents.learning.rl import make_vec_env
    from agents.learning.start import zero_mean_action

    venv = make_vec_env(
        2, 5, frame_stack=4, residual={"scale": 0.25, "base": "zone-mpc"}, env_kwargs=REALISTIC
    )
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu")
    zero_mean_action(model)
    teacher = teachers.OracleTeacher(venv.unwrapped, "zone-oracle-mpc")
    data = imitation.collect(model, venv, teacher, 4, 1.0, np.random.default_rng(0), {})
    y = imitation.imitation_targets(venv, data)
    assert (np.abs(y) <= 1).all()
    inside = (np.abs(data["teacher"] - data["base"]) < 0.25 - 1e-6).all(axis=1)
    assert inside.mean() > 0.5  # both plans stay in one step's reach of the same set-points
    np.testing.assert_allclose(
        (data["base"] + 0.25 * y)[inside], data["teacher"][inside], atol=1e-6
    )
    with pytest.raises(ValueError, match="teacher must be one of"):
        teachers.OracleTeacher(venv.unwrapped, "zone-planner")
