"""The committed benchmark snapshot (docs/data/) is what ``make run`` computes today.

The README's and the docs' benchmark tables are generated from ``docs/data/``
(``docs/generate.py``; ``tests/test_docs.py`` checks the generation).  This test runs
the two evaluations of ``make run`` as the Makefile spells them (``make -n``), each in
two halves of its policies, writing into a temporary folder, and compares their
``results.csv`` with the snapshot: a change of behaviour that moves a figure fails here
until the snapshot (and with it every table) is regenerated.

Most non-learned tuners are numpy and numba whose results have not depended on the CPU:
their rows must agree digit for digit.  A learned policy runs torch, whose BLAS picks its
kernels by the CPU, so its actions differ in their last bits from one machine to another
and an occasional step crosses the zone's boundary the other way; and a tuner that acts
on a threshold of its identification (``zone-mpc``'s jump detector) can flip a decision
the same way, through numpy's own BLAS.  Measured between two machines
(an AMD EPYC with OpenBLAS's Haswell kernels and the machine of the earlier snapshot):
the student's figures moved by at most 0.36 % of their own 95 % interval,
``student-residual``'s by 1.1 % and ``zone-adaptive-cd``'s realistic travel by 1.8 %
(tuners since retired; measured at d0ad1b6).  Such
a row must agree to :data:`SHARE` of each metric's interval, mean and interval alike
(plus the CSV's last digit).  The dt* fix of 0.2.0, the smallest deliberate change so
far, moved the student's time in zone by 5.8 % of its interval.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from make_helpers import make_run_commands

from agents.common import registry

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "docs" / "data"
SHARE = 0.03  # of a metric's 95 % interval
# Non-learned tuners whose decisions can flip with the CPU's BLAS (module docstring).
MACHINE_SENSITIVE = frozenset({"zone-mpc"})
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


def _agree(fresh: str, kept: str, learned: set[str]) -> bool:
    """Equal rows; or, for a policy in ``learned``, each metric within its interval's share."""
    if fresh == kept:
        return True
    f, k = fresh.split(","), kept.split(",")
    if f[0] not in learned or f[:4] != k[:4] or len(f) != len(k) or len(f) % 2:
        return False
    # after policy, group, runs, episodes: (mean, ci95) per metric
    a = np.array(f[4:], dtype=float).reshape(-1, 2)
    b = np.array(k[4:], dtype=float).reshape(-1, 2)
    tol = SHARE * b[:, 1:] + LAST_DIGIT
    return bool((np.abs(a - b) <= tol).all())


def test_learned_rows_are_found():
    """The tolerance applies to the trained policies only, and finds all of them."""
    ideal, realistic = _evaluate_commands()
    assert _learned(ideal) == {"ppo", "student-mpc", "bc", "iql"}
    assert _learned(realistic) == {"ppo-rig", "residual-mpc"}
    row = "fixed,all,1,48,-266.6998,48.8567"
    assert not _agree(row, "fixed,all,1,48,-266.6999,48.8567", {"ppo"})
    # the two machines' student rows agree; the dt* fix's change does not
    new, old = "student,all,5,48,91.7208,2.2367", "student,all,5,48,91.7167,2.236"
    assert _agree(new, old, {"student"})
    assert not _agree("student,all,5,48,91.72,2.24", "student,all,5,48,91.59,2.24", {"student"})
    # zone-adaptive-cd's realistic drift row on the two machines of the module docstring
    old = "zone-adaptive-cd,drift,1,24,-15.2511,16.0725,69.5208,7.7551,5.2969,0.6838"
    new = "zone-adaptive-cd,drift,1,24,-15.233,16.0722,69.5417,7.7479,5.2845,0.6736"
    assert _agree(new, old, {"zone-adaptive-cd"})
    assert not _agree(new, old, set())


def test_make_run_has_two_settings():
    assert len(_evaluate_commands()) == 2  # the ideal and the realistic setting


# The residual tuners run zone-mpc under each of their five seeds: each half of a setting
# runs on its own, so that the suite's workers share the four halves evenly.
HEAVY = frozenset({"student-mpc", "residual-mpc"})


@pytest.mark.slow
@pytest.mark.parametrize("heavy", [True, False], ids=["residual", "rest"])
@pytest.mark.parametrize(("k", "snap"), [(0, "results.csv"), (1, "realistic_results.csv")])
def test_make_run_reproduces_the_snapshot(tmp_path, k, snap, heavy):
    """``make run``'s evaluation of a setting, split in two halves of its ``--policies``.

    A row of ``results.csv`` is one policy's alone, so a half gives its policies' rows as
    the whole run does; ``evaluate.main`` runs in the worker, as ``evaluate.py`` would,
    without the figures (``--no-figures``).
    """
    from agents.benchmark import evaluate

    cmd = _evaluate_commands()[k]
    i, j = cmd.index("--out"), cmd.index("--policies")
    names = cmd[j + 1].split(",")
    half = [n for n in names if (n in HEAVY) is heavy]
    argv = cmd[2:]
    argv[j - 1] = ",".join(half)
    argv[i - 1] = str(tmp_path / "out")
    assert evaluate.main([*argv, "--no-figures"]) == 0  # the tables are what is compared
    assert not list((tmp_path / "out").glob("*.png"))
    learned = _learned(cmd) | MACHINE_SENSITIVE
    fresh = (tmp_path / "out" / "results.csv").read_text().splitlines()
    head, *kept = (DATA / snap).read_text().splitlines()
    kept = [head, *(r for r in kept if r.split(",")[0] in half)]
    assert len(fresh) == len(kept), f"{snap}: rows differ"
    bad = [(f, k) for f, k in zip(fresh, kept, strict=True) if not _agree(f, k, learned)]
    assert not bad, f"{snap}: make run no longer gives the committed snapshot: {bad}"
