"""The findings' account of the benchmark's targets agrees with the committed snapshot.

The findings page says, in words, which targets the shipped learned tuners meet and which
one is missed; these tests read ``docs/data/`` (what ``make run`` wrote, as
``docs/generate.py`` snapshots it) and fail when a new snapshot stops bearing the
words out.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parent.parent / "docs" / "data"
FINDINGS = Path(__file__).resolve().parent.parent / "docs" / "findings.md"
PAIR = re.compile(
    r"^\| (?P<p>[\w.-]+) \| (?P<vs>[\w.-]+) \| (?P<g>\w+) \| (?P<m>\w+) \| "
    r"(?P<d>[+-][\d.]+) \[(?P<lo>[+-][\d.]+), (?P<hi>[+-][\d.]+)\] \| (?P<pv>[\d.e+-]+) \|",
    re.M,
)
GAP = re.compile(r"^\| (?P<p>[\w.-]+) \| (?P<g>\w+) \| (?P<v>-?[\d.]+) \[", re.M)


def rows(name):
    with (DATA / name).open() as f:
        return {(r["policy"], r["group"]): r for r in csv.DictReader(f)}


def pairs(name):
    text = (DATA / name).read_text()
    return {
        (m["p"], m["vs"], m["g"], m["m"]): tuple(float(m[k]) for k in ("d", "lo", "hi", "pv"))
        for m in PAIR.finditer(text)
    }


def gap(name, policy, group="all"):
    text = (DATA / name).read_text()
    found = [float(m["v"]) for m in GAP.finditer(text) if (m["p"], m["g"]) == (policy, group)]
    assert found, (name, policy)
    return found[-1]


def test_the_ideal_learned_tuner_meets_its_targets():
    r, pr = rows("results.csv"), pairs("results.md")
    me, oracle = r[("student-mpc", "all")], r[("zone-oracle", "all")]
    assert float(me["time_in_zone_pct"]) >= 0.97 * float(oracle["time_in_zone_pct"])
    assert float(me["zone_margin_db"]) >= 0.92 * float(oracle["zone_margin_db"])
    diff, _, _, p = pr[("student-mpc", "zone-adaptive", "all", "episode_reward")]
    assert diff > 0
    assert p < 0.05
    for metric in ("time_in_zone_pct", "zone_margin_db"):  # and not worse on either
        assert pr[("student-mpc", "zone-adaptive", "all", metric)][0] > 0


def test_the_realistic_learned_tuner_meets_its_targets():
    pr = pairs("realistic_results.md")
    assert gap("realistic_results.md", "residual-mpc") >= 0.80
    for vs in ("zone-oracle", "zone-adaptive"):
        diff, _, _, p = pr[("residual-mpc", vs, "all", "episode_reward")]
        assert diff > 0, vs
        assert p < 0.05, vs


MISSED = {"ppo": ("nominal",), "bc": ("nominal", "drift")}
MISSED["iql"] = ("nominal", "drift")


@pytest.mark.parametrize(("policy", "groups"), MISSED.items())
def test_the_per_group_target_is_missed_where_the_findings_say(policy, groups):
    """Below zone-adaptive by more than the interval: its upper end below zero."""
    pr = pairs("results.md")
    for g in groups:
        _, _, hi, _ = pr[(policy, "zone-adaptive", g, "episode_reward")]
        assert hi < 0, (policy, g)
    targets = FINDINGS.read_text().split("## Against the oracle's targets", 1)[1]
    assert f"`{policy}`" in targets.split("\n## ", 1)[0]


def test_the_shipped_corrections_hold_the_per_group_target():
    for name, policy in (("results.md", "student-mpc"), ("realistic_results.md", "residual-mpc")):
        pr = pairs(name)
        for g in ("nominal", "drift"):
            _, lo, _, _ = pr[(policy, "zone-adaptive", g, "episode_reward")]
            assert lo > 0, (name, policy, g)


def test_the_spread_costs_the_model_and_the_valve_identification_wins_it_back():
    """The findings' "what the spread costs": zone-mpc loses reward to the spread, and
    zone-mpc-valves beats it there on the same episodes, the best causal tuner of the
    setting that is not learned (the residual on it, trained across the spread, is ahead
    on the mean); the planner bounds every tuner on every episode."""
    real, spread, pr = (
        rows("realistic_results.csv"),
        rows("spread_results.csv"),
        pairs("spread_results.md"),
    )

    def reward(table, p):
        return float(table[(p, "all")]["episode_reward"])

    assert reward(spread, "zone-mpc") < reward(real, "zone-mpc") - 5.0
    _, lo, _, p = pr[("zone-mpc-valves", "zone-mpc", "all", "episode_reward")]
    assert lo > 0
    assert p < 0.05
    causal = [k for k, g in spread if g == "all" and k not in ("zone-oracle", "zone-planner")]
    best = max(causal, key=lambda k: reward(spread, k))
    assert best == "residual-mpc-valves", best
    _, lo, _, _ = pr[("residual-mpc-valves", "zone-mpc-valves", "all", "episode_reward")]
    assert lo > 0  # the bootstrap interval of the mean difference, above 0
    from agents.common import registry

    fixed = [k for k in causal if not registry.spec(k).learned]
    assert max(fixed, key=lambda k: reward(spread, k)) == "zone-mpc-valves"
    text = (DATA / "spread_results.md").read_text()
    assert re.search(r"^\| zone-mpc-valves \| model \| all \| .* \| 0 \|$", text, re.M)
