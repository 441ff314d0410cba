"""``make run``'s command lines as the Makefile spells them (``make -n``): the snapshot tests'."""

from __future__ import annotations

import re
import shlex
import subprocess
from itertools import dropwhile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def make_run_commands() -> list[list[str]]:
    """Every command line of ``make run``, variables expanded, split as a shell would."""
    # -o: the install stamp counts as made, so make prints and never runs the install.
    out = subprocess.run(
        ["make", "-n", "-s", "run", "-o", ".venv/.installed"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    cmds = [shlex.split(line) for line in out.splitlines() if line.strip()]
    # the jobs' own lines: not the recursive make, and without the thread-count assignments
    assignment = re.compile(r"^\w+=")
    return [list(dropwhile(assignment.match, c)) for c in cmds if c[0] != "make"]
