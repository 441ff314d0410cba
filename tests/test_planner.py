"""zone-planner, the clairvoyant bound: its DP is exact, and it bounds the greedy oracle."""

import itertools

import numpy as np
import pytest
from benchmark_helpers import REALISTIC, started

from agents.baselines.planner import ZonePlanner, ZonePlannerController, travel_weight
from agents.baselines.planning import plan_path, plan_states, windows
from agents.benchmark import report
from agents.benchmark.policy_specs import make_policy
from agents.benchmark.rollout import EVAL_SEED, make_eval_env, run_policy
from agents.common import scenario_sets
from servo_env.envs.interface import interface_of
from servo_env.envs.reward import RewardFunction, ZoneMarginReward


def brute_force(wg, gx, gp, ux, up, ws, sx, sp, sux, sup, start, rx, rp, c):
    """Every path of the problem enumerated: the best value."""
    h, nx, npr = wg.shape
    states = []
    for k in range(h):
        st = [(gx[i], gp[j], ux[i], up[j], wg[k, i, j]) for i in range(nx) for j in range(npr)]
        st += [(sx[k, s], sp[k, s], sux[k, s], sup[k, s], ws[k, s]) for s in range(ws.shape[1])]
        states.append(st)
    best = -np.inf
    for path in itertools.product(*states):
        prev, total = start, 0.0
        for s in path:
            if abs(s[0] - prev[0]) > rx * (1 + 1e-9) or abs(s[1] - prev[1]) > rp * (1 + 1e-9):
                break
            total += s[4] - c * (abs(s[2] - prev[2]) + abs(s[3] - prev[3]))
            prev = s
        else:
            best = max(best, total)
    return best


@pytest.mark.parametrize("limits", [(0.3, 0.25), (np.inf, 0.25), (np.inf, np.inf)])
@pytest.mark.parametrize("c", [0.0, 0.4])
def test_dp_is_the_optimum_of_every_path(limits, c):
    # 3 x 3 grid plus one special state a step, 4 steps: 10^4 paths enumerated.
    rng = np.random.default_rng(7)
    gx, gp = np.array([0.1, 0.35, 0.7]), np.array([0.0, 0.2, 0.4])
    ux, up = 2 * gx - 1, 4 * gp - 1
    h = 4
    wg = rng.normal(size=(h, 3, 3))
    sx, sp = rng.uniform(0.1, 0.7, (h, 1)), rng.uniform(0.0, 0.4, (h, 1))
    sux, sup = 2 * sx - 1, 4 * sp - 1
    ws = rng.normal(size=(h, 1)) + 0.5
    start = np.array([0.3, 0.1, -0.4, -0.6])
    rx, rp = limits
    lox, hix = windows(gx, rx)
    lop, hip = windows(gp, rp)
    codes, value = plan_path(
        wg, gx, gp, ux, up, ws, sx, sp, sux, sup, start, rx, rp, c, lox, hix, lop, hip
    )
    want = brute_force(wg, gx, gp, ux, up, ws, sx, sp, sux, sup, start, rx, rp, c)
    assert value == pytest.approx(want, abs=1e-12)
    # the path it returns earns that value
    prev, total = start, 0.0
    for k, code in enumerate(codes):
        i, j = divmod(code, 3)
        if code < 9:
            s = (gx[i], gp[j], ux[i], up[j], wg[k, i, j])
        else:
            s = (sx[k, 0], sp[k, 0], sux[k, 0], sup[k, 0], ws[k, 0])
        assert abs(s[0] - prev[0]) <= rx * (1 + 1e-9)
        assert abs(s[1] - prev[1]) <= rp * (1 + 1e-9)
        total += s[4] - c * (abs(s[2] - prev[2]) + abs(s[3] - prev[3]))
        prev = s
    assert total == pytest.approx(value, abs=1e-12)


@pytest.mark.parametrize("limits", [(0.3, 0.25), (np.inf, np.inf)])
def test_tube_dp_is_the_optimum_of_every_path(limits):
    # 4 states a step of their own, 5 steps: 4^5 paths enumerated (the refinement's DP).
    rng = np.random.default_rng(11)
    h, ns = 5, 4
    x, p = rng.uniform(0.1, 0.7, (h, ns)), rng.uniform(0.0, 0.4, (h, ns))
    w = rng.normal(size=(h, ns))
    start = np.array([0.3, 0.1, -0.4, -0.6])
    rx, rp = limits
    no_grid = np.full((h, 1, 1), -np.inf)  # brute_force's grid: one state never worth taking
    want = brute_force(
        no_grid, [9.0], [9.0], [0.0], [0.0], w, x, p, 2 * x - 1, 4 * p - 1, start, rx, rp, 0.4
    )
    codes, value = plan_states(w, x, p, 2 * x - 1, 4 * p - 1, start, rx, rp, 0.4)
    assert np.isfinite(want)
    assert value == pytest.approx(want, abs=1e-12)
    k = np.arange(h)
    got = brute_force(
        no_grid, [9.0], [9.0], [0.0], [0.0], w[k, codes][:, None], x[k, codes][:, None],
        p[k, codes][:, None], 2 * x[k, codes][:, None] - 1, 4 * p[k, codes][:, None] - 1,
        start, rx, rp, 0.4,
    )  # fmt: skip
    assert got == pytest.approx(value, abs=1e-12)  # the path it returns earns that value


@pytest.fixture(scope="module")
def test_set():
    return scenario_sets.load("test")


def test_without_limits_or_travel_the_plan_is_greedy(test_set):
    """No rate limit, no travel weight: the episode splits into its steps, and the plan
    takes each step's best state -- the greedy optimum over the planner's states."""
    scen = test_set[0][:6]
    venv = started(scen, {"reward": ZoneMarginReward(travel_weight=0.0)})
    core = venv.core
    planner = ZonePlanner(interface_of(venv))
    assert planner.c == 0.0
    assert planner.limits is None
    sched = core.schedule(200)
    for b in range(len(scen)):
        prob = planner.problem(sched[b], (core.x0[b], core.pr[b]), core.u[b])
        plan = prob.solve(planner.map)
        per_step = np.maximum(prob.wg.reshape(200, -1).max(axis=1), prob.ws.max(axis=1))
        assert plan.value == pytest.approx(per_step.sum(), abs=1e-9)
        # and the greedy oracle's own best tuning is among the states it compared
        assert (per_step >= prob.ws[:, 1] - 1e-12).all()


@pytest.mark.parametrize("setting", ["ideal", "realistic"])
def test_planner_bounds_the_greedy_oracle_on_every_test_episode(test_set, setting):
    scen, _groups = test_set
    kw = REALISTIC if setting == "realistic" else {}
    venv = make_eval_env(scen, 200, kw)
    oracle = run_policy(make_policy("zone-oracle", venv), venv, 200)["reward"].sum(axis=1)
    venv = make_eval_env(scen, 200, kw)
    pol = make_policy("zone-planner", venv)
    assert isinstance(pol, ZonePlannerController)
    earned = run_policy(pol, venv, 200)["reward"].sum(axis=1)
    assert (earned >= oracle).all()
    # what it planned is what the env paid (float32 rewards: ~1e-6 over 200 steps)
    planned = np.array([p.value for p in pol.plans])
    assert np.abs(planned - earned).max() < 1e-4
    # a margin, not a tie: the plan anticipates jumps and saves travel
    assert (earned - oracle).mean() > (3.0 if setting == "realistic" else 1.0)


# Episodes of bench/bench_bound.py's set (kind, seed offset, index within the kind,
# episode) on which student-mpc beat the plan over the grid (bench/results/bound.json
# of the grid's planner: 8 steady and 3 load-step episodes of 200 ideal ones), and its
# episode reward there (the best of its seeds).
BEATEN = [
    ("steady", 2, 2, 52, 4.507854),  # student-mpc.s3
    ("steady", 2, 3, 53, 37.628391),  # student-mpc.s1
    ("load_steps", 4, 4, 104, 56.801759),  # student-mpc.s3
]


def test_the_plan_bounds_the_tuners_that_beat_the_grid():
    """The refined plan with its peak candidate earns more than what beat the grid."""
    from agents.common.scenario_sets import CONTROL_INTERVAL, DURATION
    from servo_env.scenarios.generators import nominal_scenarios

    kinds = {
        "steady": nominal_scenarios(p_hold=1.0, p_jump=0.0),
        "load_steps": nominal_scenarios(v_off=0.15, v_amp=0.1, p_hold=0.0, p_jump=1.0),
    }
    scen = [
        kinds[kind].sample_many(j + 1, 11_000_000 + k, DURATION, CONTROL_INTERVAL)[j]
        for kind, k, j, _, _ in BEATEN
    ]
    venv = make_eval_env(scen, 200, {})
    pol = make_policy("zone-planner", venv)
    seeds = [EVAL_SEED + e for *_, e, _ in BEATEN]
    earned = run_policy(pol, venv, 200, seeds=seeds)["reward"].sum(axis=1)
    assert (earned > np.array([r for *_, r in BEATEN])).all(), earned
    # the grid alone could not: even each step's best grid state, travel free, earns less
    core = started(scen, {}).core
    sched = core.schedule(200)
    for b, (*_, tuner) in enumerate(BEATEN):
        prob = pol.planner.problem(sched[b], (core.x0[b], core.pr[b]), core.u[b])
        assert prob.wg.max(axis=(1, 2)).sum() < tuner


def test_schedule_is_what_the_steps_meet(test_set):
    scen = test_set[0][:3]
    venv = started(scen, REALISTIC)
    sched = venv.core.schedule(5)
    assert sched.shape == (3, 6, 4)
    rng = np.random.default_rng(0)
    for k in range(1, 6):
        _, _, _, infos = venv.step(rng.uniform(-1, 1, (3, 2)))
        got = [[i["condition"][q] for q in ("v_off", "v_amp", "t_l", "temperature")] for i in infos]
        np.testing.assert_array_equal(np.array(got), sched[:, k])
    with pytest.raises(ValueError, match="steps"):
        venv.core.schedule(0)


def test_a_reward_not_linear_in_travel_is_refused():
    class Squared(RewardFunction):
        name = "squared_travel"

        def __call__(self, q, travel):
            return np.clip(q["margin"], -10, 3) - 0.1 * travel**2

        @property
        def reward_range(self):
            return (-10.4, 3.0)

    assert travel_weight(ZoneMarginReward(travel_weight=0.25)) == pytest.approx(0.25)
    with pytest.raises(ValueError, match=r"squared_travel.*not linear in the travel"):
        travel_weight(Squared())


def test_an_episode_above_the_planner_is_reported(tmp_path):
    n = 6
    groups = ["a"] * 3 + ["b"] * 3
    base = {k: np.zeros(n) for k in report.METRICS}

    def pol(reward):
        return {**base, "episode_reward": np.asarray(reward, float)}

    metrics = {
        "zone-table": pol([0, 0, 0, 0, 0, 0]),
        "zone-planner": pol([10, 10, 10, 10, 10, 10]),
        "tuner": pol([5, 5, 11, 5, 5, 5]),  # above the bound on episode 2
    }
    tables = report.write(tmp_path, metrics, groups, [])
    rows = {(r["policy"], r["group"]): r for r in tables["gap"]}
    assert rows[("tuner", "a")]["violations"] == 1
    assert rows[("tuner", "b")]["violations"] == 0
    assert rows[("tuner", "all")]["gap_closed"] == pytest.approx(36 / 60)
    assert rows[("zone-table", "all")]["gap_closed"] == 0.0
    lo, hi = rows[("tuner", "all")]["gap_closed_lo"], rows[("tuner", "all")]["gap_closed_hi"]
    assert lo <= 0.6 <= hi
    text = (tmp_path / "results.md").read_text()
    assert "## Against the planner" in text
    assert "| tuner | observations | a | **0.700**" in text  # its track's only tuner
    assert (tmp_path / "gap.csv").read_text().startswith("policy,uses,group,gap_closed")


def test_the_gap_goes_by_track_with_each_tracks_best(tmp_path):
    """Rows by track (registry.USES's order) in each group; each track's best marked."""
    n = 4
    groups = ["a"] * n
    base = {k: np.zeros(n) for k in report.METRICS}

    def pol(reward):
        return {**base, "episode_reward": np.full(n, float(reward))}

    metrics = {
        "zone-table": pol(0),
        "zone-planner": pol(10),
        "oracle": pol(9),
        "mpc": pol(8),
        "policy": pol(3),
        "student": pol(5),
    }
    tracks = {"oracle": "condition", "mpc": "model", "student": "model", "zone-table": "model"}
    tables = report.write(tmp_path, metrics, groups, [], tracks=tracks)
    got = [(r["policy"], r["uses"], r["best_in_track"]) for r in tables["gap"]]
    assert got == [
        ("policy", "observations", True),
        ("zone-table", "model", False),
        ("mpc", "model", True),
        ("student", "model", False),
        ("oracle", "condition", True),
    ]
    assert "| mpc | model | a | **0.800**" in (tmp_path / "results.md").read_text()
