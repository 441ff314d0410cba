"""The committed benchmark snapshot (docs/data/) is what ``make run`` computes today.

The README's and the docs' benchmark tables are generated from ``docs/data/``
(``docs/generate.py``; ``tests/test_docs.py`` checks the generation).  Two checks tie the
snapshot to ``make run``:

* its tables are its episodes aggregated: ``results.csv`` is what ``agents.benchmark.report``
  makes of ``episodes.csv`` (per tuner, run and episode), to the table's last digit;
* ``make run``'s evaluations, as the Makefile spells them (``make -n``), run here on a
  sample of the episodes (:data:`SAMPLE`, ``evaluate.py --episodes``: each episode with
  its own scenario and seed, so its rows are the whole run's), in two halves of their
  policies, and give the committed rows of ``episodes.csv``: a change of behaviour that
  moves an episode fails here until the snapshot (and with it every table) is
  regenerated.  Every tuner, seed and group is in the sample (and were an episode's rows
  to depend on the other episodes of its env batch, the comparison would fail).

Most non-learned tuners are numpy and numba whose results have not depended on the CPU:
their rows must agree digit for digit.  A learned policy runs torch, whose BLAS picks its
kernels by the CPU, so its actions differ in their last bits from one machine to another
and an occasional step crosses the zone's boundary the other way; and a tuner that acts
on a threshold of its identification (``zone-mpc``'s jump detector) can flip a decision
the same way, through numpy's own BLAS.  Measured between two machines
(an AMD EPYC with OpenBLAS's Haswell kernels and the machine of the earlier snapshot):
the student's figures moved by at most 0.36 % of their own 95 % interval,
``student-residual``'s by 1.1 % and ``zone-adaptive-cd``'s realistic travel by 1.8 %
(tuners since retired; measured at d0ad1b6).  Such a tuner's sample means must agree to
:data:`SHARE` of each metric's interval in ``results.csv`` (plus the CSV's last digit).
The dt* fix of 0.2.0, the smallest deliberate change so far, moved the student's time in
zone by 5.8 % of its interval.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from make_helpers import make_run_commands

from agents.common import registry
from agents.common.arguments import parse_episodes

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "docs" / "data"
SHARE = 0.03  # of a metric's 95 % interval
# Non-learned tuners whose decisions can flip with the CPU's BLAS (module docstring).
# zone-planner too: its dynamic programme's choices between near-equal paths turn on the
# last bits of BLAS's products (measured: with the plant spread, 2 of the 12 sampled
# episodes moved by 0.005 reward between one and two OpenBLAS threads).
MACHINE_SENSITIVE = frozenset({"zone-mpc", "zone-mpc-valves", "zone-planner"})
LAST_DIGIT = 1e-4


def _evaluate_commands() -> list[list[str]]:
    """The ``evaluate.py`` command lines of ``make run``, variables expanded."""
    return [c for c in make_run_commands() if "evaluate.py" in c]


def _learned(cmd: list[str]) -> set[str]:
    """The table names of the trained policies of an ``evaluate.py`` command line.

    A registered learned tuner's name, or ``NAME=KIND:PATH``; seeds ``NAME.sK`` pool as
    ``NAME``.
    """
    specs = cmd[cmd.index("--policies") + 1].split(",")
    named = {s for s in specs if s in registry.names(learned=True)}
    return named | {s.split("=")[0].split(".s")[0] for s in specs if "=" in s and ":" in s}


def test_learned_rows_are_found():
    """The tolerance applies to the trained policies only, and finds all of them."""
    ideal, realistic, spread = _evaluate_commands()
    assert _learned(ideal) == {"ppo", "policy", "student-mpc", "bc", "iql"}
    assert _learned(realistic) == {"ppo-rig", "residual-mpc"}
    assert _learned(spread) == {"ppo-rig", "residual-mpc", "residual-mpc-valves"}


def test_make_run_has_three_settings():
    # the ideal and the realistic setting, and the realistic one with the plant spread
    assert len(_evaluate_commands()) == 3
    assert "plant_spread:'rig'" in _evaluate_commands()[2]


# The residual tuners run zone-mpc under each of their five seeds: each half of a setting
# runs on its own, so that the suite's workers share the four halves evenly.
HEAVY = frozenset({"student-mpc", "residual-mpc", "residual-mpc-valves"})
SAMPLE = "0:48:4"  # every fourth test episode: six nominal, six drifting
# the spread setting's tuners are the realistic ones, whose code the realistic sample
# runs: every eighth episode (three nominal, three drifting) keeps the suite's time
SAMPLES = {"spread_results.csv": "0:48:8"}
EPISODES = {
    "results.csv": "episodes.csv",
    "realistic_results.csv": "realistic_episodes.csv",
    "spread_results.csv": "spread_episodes.csv",
}
METRIC_COLS = slice(5, None)  # episodes.csv: policy, run, label, episode, group, metrics...


def _summary(snap: str) -> dict[tuple[str, str], dict[str, str]]:
    with (DATA / snap).open(newline="") as f:
        return {(r["policy"], r["group"]): r for r in csv.DictReader(f)}


def _episodes(snap: str) -> list[dict[str, str]]:
    with (DATA / EPISODES[snap]).open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("snap", sorted(EPISODES))
def test_the_tables_are_the_episodes_aggregated(snap):
    """``results.csv`` is ``report.summary_rows`` of the committed ``episodes.csv``.

    The episodes' metrics are kept to 6 places and the table's to 4, so a recomputed
    figure may differ in its last digit where the mean sits on a rounding edge.
    """
    from agents.benchmark import report

    rows = _episodes(snap)
    labels = list(dict.fromkeys(r["label"] for r in rows))
    first = [r for r in rows if r["label"] == labels[0]]
    groups = [r["group"] for r in first]
    metrics = {
        lb: {k: np.array([float(r[k]) for r in rows if r["label"] == lb]) for k in report.METRICS}
        for lb in labels
    }
    pooled, _ = report.pool(metrics)
    fresh = report.summary_rows(pooled, groups)
    kept = _summary(snap)
    assert [(r["policy"], r["group"]) for r in fresh] == list(kept)
    for r in fresh:
        k = kept[(r["policy"], r["group"])]
        assert (str(r["runs"]), str(r["episodes"])) == (k["runs"], k["episodes"])
        for m in report.METRICS:
            for col in (m, f"{m}_ci95"):
                assert abs(r[col] - float(k[col])) <= LAST_DIGIT * 1.01, (r["policy"], col)


@pytest.mark.slow
@pytest.mark.parametrize("heavy", [True, False], ids=["residual", "rest"])
@pytest.mark.parametrize(
    ("k", "snap"), [(0, "results.csv"), (1, "realistic_results.csv"), (2, "spread_results.csv")]
)
def test_make_run_reproduces_the_snapshot(tmp_path, k, snap, heavy):
    """``make run``'s evaluation of a setting on :data:`SAMPLE`, in two halves of its policies.

    A row of ``episodes.csv`` is one policy's on one episode alone, so a half on a sample
    gives the whole run's rows; ``evaluate.main`` runs in the worker, as ``evaluate.py``
    would, without the figures (``--no-figures``).
    """
    from agents.benchmark import evaluate

    cmd = _evaluate_commands()[k]
    i, j = cmd.index("--out"), cmd.index("--policies")
    names = cmd[j + 1].split(",")
    half = [n for n in names if (n in HEAVY) is heavy]
    argv = cmd[2:]
    argv[j - 1] = ",".join(half)
    argv[i - 1] = str(tmp_path / "out")
    sample_arg = SAMPLES.get(snap, SAMPLE)
    assert evaluate.main([*argv, "--episodes", sample_arg, "--no-figures"]) == 0
    assert not list((tmp_path / "out").glob("*.png"))
    with (tmp_path / "out" / "episodes.csv").open(newline="") as f:
        fresh = list(csv.DictReader(f))
    sample = {str(e) for e in parse_episodes(sample_arg, 48)}
    kept = [r for r in _episodes(snap) if r["policy"] in half and r["episode"] in sample]
    key = ("policy", "run", "label", "episode", "group")
    assert [[r[c] for c in key] for r in fresh] == [[r[c] for c in key] for r in kept], snap
    assert {r["group"] for r in fresh} == {"nominal", "drift"}
    sensitive = _learned(cmd) | MACHINE_SENSITIVE
    bad = [
        (f["label"], f["episode"])
        for f, r in zip(fresh, kept, strict=True)
        if f["policy"] not in sensitive and f != r
    ]
    assert not bad, f"{snap}: make run no longer gives the committed episodes: {bad[:5]}"
    summary = _summary(snap)
    for pol in sorted(sensitive & set(half)):
        a = np.array([[float(x) for x in list(r.values())[METRIC_COLS]] for r in fresh
                      if r["policy"] == pol])  # fmt: skip
        b = np.array([[float(x) for x in list(r.values())[METRIC_COLS]] for r in kept
                      if r["policy"] == pol])  # fmt: skip
        cols = list(fresh[0])[METRIC_COLS]
        ci = np.array([float(summary[(pol, "all")][f"{c}_ci95"]) for c in cols])
        tol = SHARE * ci + LAST_DIGIT
        moved = np.abs(a.mean(axis=0) - b.mean(axis=0))
        assert (moved <= tol).all(), (snap, pol, dict(zip(cols, moved, strict=True)))
