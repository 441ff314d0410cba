"""The benchmark's statistics: IQM with stratified-bootstrap intervals, paired tests."""

import warnings

import numpy as np
import pytest

from agents.benchmark.stats import (
    _stratified_resamples,
    aggregate,
    iqm,
    paired,
    probability_of_improvement,
)


def test_iqm_ignores_the_outer_quartiles():
    x = np.array([[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 1000.0]])
    assert iqm(x) == pytest.approx(3.5)  # mean of 2, 3, 4, 5
    assert iqm(x[0]) == iqm(x)


def test_intervals_cover_the_truth_and_shrink_with_runs():
    rng = np.random.default_rng(0)
    one = aggregate({"p": rng.normal(1.0, 1.0, (1, 48))})["p"]
    five = aggregate({"p": rng.normal(1.0, 1.0, (5, 48))})["p"]
    for r in (one, five):
        assert r["iqm_lo"] < 1.0 < r["iqm_hi"]
        assert r["mean_lo"] < 1.0 < r["mean_hi"]
    assert five["mean_hi"] - five["mean_lo"] < one["mean_hi"] - one["mean_lo"]
    const = aggregate({"c": np.zeros(48)})["c"]
    assert const["iqm_lo"] == const["iqm_hi"] == 0.0


def test_paired_test_sees_a_small_consistent_gain_that_unpaired_intervals_miss():
    """Episodes vary far more than the policies differ (sd 1 vs a 0.1 gain): the
    per-policy intervals overlap, yet the pairing makes the gain plain (p < 1e-6)."""
    rng = np.random.default_rng(1)
    base = rng.normal(0.0, 1.0, 48)
    a, b = base + 0.1 + rng.normal(0, 0.02, 48), base
    agg = aggregate({"a": a, "b": b})
    assert agg["a"]["mean_lo"] < agg["b"]["mean_hi"]  # overlapping intervals
    r = paired(a, b)
    assert r["p_wilcoxon"] < 1e-6
    assert r["diff_lo"] > 0.05
    assert r["wins"] == 48
    assert paired(b, b)["p_wilcoxon"] == 1.0
    with pytest.raises(ValueError, match="same episodes"):
        paired(a, b[:10])
    one = paired(a[:1], b[:1])  # a group of one episode: a difference, no interval or test
    assert one["diff"] == pytest.approx(a[0] - b[0])
    assert np.isnan(one["p_wilcoxon"])


def test_evaluate_groups_from_the_file_pooled_runs_and_episode_csv(tmp_path):
    """A scenario file with its own group names gets a row per group (and "all"); labels
    NAME.sN pool into one policy over runs; episodes.csv has a row per policy, run and
    episode; the aggregate, paired and oracle sections are written."""
    import csv

    from agents.benchmark import evaluate
    from agents.common import scenario_sets
    from servo_env.scenarios.file import save_scenarios

    scen, _ = scenario_sets.load("val")
    path = tmp_path / "set.json"
    save_scenarios(path, scen[:4], {"groups": ["cold", "cold", "hot", "hot"]})
    out = tmp_path / "rep"
    assert (
        evaluate.main(
            [
                "--policies",
                "conventional,zone-table,a.s1=fixed,a.s2=fixed,zone-adaptive,zone-oracle",
                "--scenarios",
                str(path),
                "--out",
                str(out),
                "--horizon",
                "12",
            ]
        )
        == 0
    )
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert {(r["policy"], r["group"]) for r in rows} >= {
        ("a", "cold"),
        ("a", "hot"),
        ("a", "all"),
        ("zone-oracle", "hot"),
    }
    assert {r["runs"] for r in rows if r["policy"] == "a"} == {"2"}
    with open(out / "episodes.csv") as f:
        eps = list(csv.DictReader(f))
    assert len([e for e in eps if e["policy"] == "a"]) == 2 * 4
    assert {e["run"] for e in eps if e["policy"] == "a"} == {"1", "2"}
    md = (out / "results.md").read_text()
    for section in (
        "## Aggregates over runs and episodes",
        "## Paired comparisons",
        "Wilcoxon",
        "## Against the oracle",
        "Pooled runs: a: a.s1, a.s2",
        "conventional (reference)",
        "zone-adaptive condition identification",
    ):
        assert section in md, section
    for f in ("episodes.png", "traces.png", "tunings.png"):
        assert (out / f).stat().st_size > 1000


def test_aggregate_is_reproducible_whatever_the_global_generator_holds():
    # rliable resampled from numpy's global generator, so its intervals moved from call to
    # call unless the global generator was seeded; the Generator of aggregate must not
    # read it, nor advance it.
    rng = np.random.default_rng(3)
    scores = {"a": rng.normal(size=48), "b": rng.normal(size=(5, 48))}
    np.random.seed(1)  # noqa: NPY002  (the global generator is the subject)
    first = aggregate(scores)
    np.random.seed(2)  # noqa: NPY002  (the global generator is the subject)
    before = np.random.get_state()  # noqa: NPY002
    second = aggregate(scores)
    assert first == second
    # ...and the caller's generator is left where it was.
    after = np.random.get_state()  # noqa: NPY002
    assert before[0] == after[0]
    np.testing.assert_array_equal(before[1], after[1])
    assert before[2:] == after[2:]
    # A policy's interval is its own: not moved by the other policies of the call.
    assert aggregate({"b": scores["b"]})["b"] == first["b"]
    assert aggregate({"z": np.zeros(48), **scores})["a"] == first["a"]


def test_the_stratified_resample_draws_episodes_then_runs_within_each():
    """``x[i, j] = 100 j + i`` tells each resampled entry's episode and run apart."""
    runs, episodes = 5, 48
    x = 100.0 * np.arange(episodes)[None] + np.arange(runs)[:, None]
    xb = _stratified_resamples(x, 200, np.random.default_rng(0))
    assert xb.shape == (200, runs, episodes)
    ep, run = xb[:, 0] // 100, xb % 100
    assert (xb // 100 == ep[:, None]).all()  # a resampled column is one episode
    # Both with replacement: episodes repeat within a resample, runs within a column
    # (all but 5! / 5**5 = 4 % of the columns).
    assert all(len(np.unique(e)) < episodes for e in ep)
    assert (np.diff(np.sort(run, axis=1), axis=1) == 0).any(axis=1).mean() > 0.9
    # A uniform draw of the episodes (mean 23.5) and of the runs (mean 2).
    assert ep.mean() == pytest.approx((episodes - 1) / 2, abs=0.5)
    assert run.mean() == pytest.approx((runs - 1) / 2, abs=0.05)


def test_iqm_is_rliables_aggregate_iqm():
    metrics = pytest.importorskip("rliable.metrics")
    rng = np.random.default_rng(4)
    for shape in ((5, 48), (1, 48), (3, 7), (1, 1)):  # 3 x 7: N = 21 not a multiple of 4
        x = rng.standard_t(2, shape)
        assert iqm(x) == float(metrics.aggregate_iqm(x)), shape


def test_probability_of_improvement_is_rliables():
    metrics = pytest.importorskip("rliable.metrics")
    rng = np.random.default_rng(5)
    for ra, rb, e in ((5, 1, 48), (1, 1, 48), (5, 5, 48), (3, 4, 10)):
        # Rounded to one digit, so that ties (a half each) are common.
        a, b = rng.normal(size=(ra, e)).round(1), rng.normal(size=(rb, e)).round(1)
        b[:, :3] = a[0, :3]  # whole-episode ties too (rliable's array_equal branch)
        ours = probability_of_improvement(a, b)
        assert ours == pytest.approx(float(metrics.probability_of_improvement(a, b)), abs=1e-12)
        assert paired(a, b)["prob_improvement"] == ours
    assert probability_of_improvement(a, a) == 0.5


def test_intervals_agree_with_rliables_within_monte_carlo_error():
    """Same resampling scheme, other random draws: the endpoints agree to within a few
    Monte-Carlo standard errors.  At 2000 resamples an endpoint's seed-to-seed sd is
    about 2 % of the interval's width (measured over 30 seeds, 5 x 48), so the difference
    of two independent estimates has an sd of about 3 %; 10 % is 3.5 of them."""
    library = pytest.importorskip("rliable.library")
    metrics = pytest.importorskip("rliable.metrics")
    rng = np.random.default_rng(6)
    episode = rng.normal(0.0, 1.0, 48)  # shared difficulty: the episodes vary most
    scores = {
        "learned": episode + 0.5 + rng.normal(0.0, 0.5, (5, 48)),
        "skewed": -np.exp(0.8 * episode + rng.normal(0.0, 0.4, (5, 48))),
        "baseline": (episode + rng.normal(0.0, 0.3, 48))[None],
    }
    ours = aggregate(scores)
    state = np.random.get_state()  # noqa: NPY002  (rliable draws from the global generator)
    try:
        np.random.seed(0)  # noqa: NPY002
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # arch's RandomState
            point, ci = library.get_interval_estimates(
                scores,
                lambda x: np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)]),
                task_bootstrap=True,
                reps=2000,
            )
    finally:
        np.random.set_state(state)  # noqa: NPY002
    for k, r in ours.items():
        for i, s in enumerate(("iqm", "mean")):
            assert r[s] == float(point[k][i]), (k, s)
            lo, hi = ci[k][:, i]
            assert r[f"{s}_lo"] == pytest.approx(lo, abs=0.1 * (hi - lo)), (k, s)
            assert r[f"{s}_hi"] == pytest.approx(hi, abs=0.1 * (hi - lo)), (k, s)
            assert r[f"{s}_lo"] < r[s] < r[f"{s}_hi"], (k, s)
