"""The tracking benchmark's committed snapshot is what ``make run`` computes today.

``docs/closed_loop.md``'s tables and figures are generated from
``docs/data/tracking_results.*`` (``docs/generate.py``; ``tests/test_docs.py`` checks the
generation).  This test runs ``make run``'s ideal-sensor tracking benchmark exactly as
the Makefile spells it (``make -n``), into a temporary folder, and compares its
``results.csv`` with the snapshot.  The learned tuner runs torch, whose kernels differ in
their last bits between CPUs, so it must agree to 1 % of its own 95 % interval.  The
non-learned tuners (numpy and numba) are not bit-for-bit portable either: between an
AMD EPYC (OpenBLAS's Haswell kernels) and the machine of the snapshot every row moved in
its 6th or 7th digit, at most 4.7e-6 relative (``settling-table``, 1.5e-3 of a return of
-628), with the same code.  They must agree to :data:`REL` relative, about twice that,
which still fails on any change of behaviour.
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
from make_helpers import make_run_commands

REPO = Path(__file__).resolve().parent.parent
SNAPSHOT = REPO / "docs" / "data" / "tracking_results.csv"
LEARNED = {"ppo"}
SHARE = 0.01
REL = 1e-5


def _command() -> list[str]:
    cmds = [c for c in make_run_commands() if "agents.benchmark.tracking" in c]
    ideal = [c for c in cmds if "--sensors" not in c]
    assert len(ideal) == 1, cmds
    return ideal[0]


def _rows(path: Path) -> dict[str, dict[str, float]]:
    with path.open() as f:
        return {r.pop("tuner"): {k: float(v) for k, v in r.items()} for r in csv.DictReader(f)}


@pytest.mark.slow
def test_make_run_reproduces_the_tracking_snapshot(tmp_path):
    cmd = _command()
    i = cmd.index("--out")
    cmd = [sys.executable, *cmd[1 : i + 1], str(tmp_path), *cmd[i + 2 :]]
    subprocess.run(cmd, cwd=REPO, check=True, capture_output=True, text=True)
    fresh, kept = _rows(tmp_path / "results.csv"), _rows(SNAPSHOT)
    assert list(fresh) == list(kept)
    for tuner, row in kept.items():
        if tuner in LEARNED:
            tol = SHARE * (row["mean_hi"] - row["mean_lo"])
            for k, v in row.items():
                if k != "gap_closed":
                    assert fresh[tuner][k] == pytest.approx(v, abs=tol), (tuner, k)
        else:
            assert list(fresh[tuner]) == list(row), tuner
            for k, v in row.items():
                assert fresh[tuner][k] == pytest.approx(v, rel=REL), (tuner, k)
