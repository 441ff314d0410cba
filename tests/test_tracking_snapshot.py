"""The tracking benchmark's committed snapshot is what ``make run`` computes today.

``docs/closed_loop.md``'s tables and figures are generated from
``docs/data/tracking_results.*`` (``docs/generate.py``; ``tests/test_docs.py`` checks the
generation).  Two checks tie the snapshot to ``make run``:

* its tables are its episodes aggregated: ``tracking_results.csv`` (and the rig's) is
  ``agents.benchmark.stats.aggregate`` and the gap closed of the committed
  ``episodes.csv``, to rounding;
* ``make run``'s ideal-sensor tracking benchmark, as the Makefile spells it (``make -n``),
  runs here on its first :data:`SAMPLE` episodes (``--episodes``; each episode's rows are
  those of the whole run) and gives the committed rows.

The learned tuners run torch, whose kernels differ in their last bits between CPUs, so
each one's sample mean must agree to 1 % of its own 95 % interval.  The non-learned tuners
(numpy and numba) are not bit-for-bit portable either: between an AMD EPYC (OpenBLAS's
Haswell kernels) and the machine of the snapshot every row moved in its 6th or 7th
digit, at most 4.7e-6 relative (``settling-table``, 1.5e-3 of a return of -628), with the
same code.  Their episodes must agree to :data:`REL` relative, about twice that, which
still fails on any change of behaviour.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from make_helpers import make_run_commands

from agents.common import registry

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "docs" / "data"
LEARNED = set(registry.names(registry.TRACKING, learned=True))
SHARE = 0.01
REL = 1e-5
SAMPLE = 12  # of the 48 test episodes
FIELDS = ("return", "error", "error_true")


def _command() -> list[str]:
    cmds = [c for c in make_run_commands() if "agents.benchmark.tracking" in c]
    ideal = [c for c in cmds if "--sensors" not in c]
    assert len(ideal) == 1, cmds
    return ideal[0]


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _results(path: Path) -> dict[str, dict[str, float]]:
    return {r.pop("tuner"): {k: float(v) for k, v in r.items()} for r in _csv(path)}


@pytest.mark.parametrize("setting", ["", "_rig"])
def test_the_tables_are_the_episodes_aggregated(setting):
    from agents.benchmark.stats import aggregate
    from agents.benchmark.tracking import gap_closed

    rows = _csv(DATA / f"tracking{setting}_episodes.csv")
    res = {}
    for tuner in dict.fromkeys(r["tuner"] for r in rows):
        mine = [r for r in rows if r["tuner"] == tuner]
        runs = len({r["run"] for r in mine})
        ret = np.array([float(r["return"]) for r in mine]).reshape(runs, -1)
        res[tuner] = {"return": ret if runs > 1 else ret[0]}
    stats, gap = aggregate({k: v["return"] for k, v in res.items()}), gap_closed(res)
    kept = _results(DATA / f"tracking{setting}_results.csv")
    assert list(kept) == list(res)
    for tuner, row in kept.items():
        got = {**stats[tuner], "gap_closed": gap[tuner]}
        for k, v in row.items():
            assert got[k] == pytest.approx(v, rel=1e-12, abs=1e-12), (tuner, k)


@pytest.mark.slow
def test_make_run_reproduces_the_tracking_snapshot(tmp_path):
    from agents.benchmark import tracking

    cmd = _command()
    i = cmd.index("--out")
    argv = [*cmd[3 : i + 1], str(tmp_path), *cmd[i + 2 :]]
    assert cmd[1:3] == ["-m", "agents.benchmark.tracking"], cmd
    assert tracking.main([*argv, "--episodes", str(SAMPLE), "--no-figures"]) == 0
    assert not list(tmp_path.glob("*.png"))
    fresh = _csv(tmp_path / "episodes.csv")
    kept = [r for r in _csv(DATA / "tracking_episodes.csv") if int(r["episode"]) < SAMPLE]
    key = ("tuner", "run", "episode", "seed")
    assert [[r[c] for c in key] for r in fresh] == [[r[c] for c in key] for r in kept]
    summary = _results(DATA / "tracking_results.csv")
    for tuner in dict.fromkeys(r["tuner"] for r in kept):
        a = np.array([[float(r[q]) for q in FIELDS] for r in fresh if r["tuner"] == tuner])
        b = np.array([[float(r[q]) for q in FIELDS] for r in kept if r["tuner"] == tuner])
        if tuner in LEARNED:
            tol = SHARE * (summary[tuner]["mean_hi"] - summary[tuner]["mean_lo"])
            moved = np.abs(a.mean(axis=0) - b.mean(axis=0))
            assert (moved <= tol).all(), (tuner, moved, tol)
        else:
            np.testing.assert_allclose(a, b, rtol=REL, atol=0, err_msg=tuner)
