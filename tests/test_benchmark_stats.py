"""The benchmark's statistics: IQM with stratified-bootstrap intervals, paired tests."""

import numpy as np
import pytest

from agents.benchmark.stats import aggregate, iqm, paired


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
    # rliable resamples from numpy's global generator: without a seed of its own, two
    # calls on the same scores gave intervals apart by ~1 % of their width.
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
