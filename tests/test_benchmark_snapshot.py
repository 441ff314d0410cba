"""The committed benchmark snapshot (docs/data/) is what ``make run`` computes today.

The README's and the docs' benchmark tables are generated from ``docs/data/``
(``docs/generate.py``; ``tests/test_docs.py`` checks the generation).  This test runs
the two evaluations of ``make run`` exactly as the Makefile spells them (``make -n``),
writing into a temporary folder, and compares their ``results.csv`` with the snapshot
digit for digit: a change of behaviour that moves a figure fails here until the
snapshot (and with it every table) is regenerated.
"""

from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "docs" / "data"


def _evaluate_commands() -> list[list[str]]:
    """The ``evaluate.py`` command lines of ``make run``, variables expanded."""
    # -o: the install stamp counts as made, so make prints and never runs the install.
    out = subprocess.run(
        ["make", "-n", "-s", "run", "-o", ".venv/.installed"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return [shlex.split(line) for line in out.splitlines() if " evaluate.py " in line]


@pytest.mark.slow
def test_make_run_reproduces_the_snapshot(tmp_path):
    cmds = _evaluate_commands()
    assert len(cmds) == 2, cmds  # the ideal and the realistic setting
    for cmd, snap in zip(cmds, ("results.csv", "realistic_results.csv"), strict=True):
        i = cmd.index("--out")
        out = tmp_path / snap.removesuffix(".csv")
        cmd = [sys.executable, *cmd[1 : i + 1], str(out), *cmd[i + 2 :]]
        subprocess.run(cmd, cwd=REPO, check=True, capture_output=True, text=True)
        fresh = (out / "results.csv").read_text().splitlines()
        kept = (DATA / snap).read_text().splitlines()
        assert fresh == kept, f"{snap}: make run no longer gives the committed snapshot"
