"""Where the agents package keeps its shipped files.

``DATA`` holds the zone table, the scenario sets and the shipped policies;
``HYPERPARAMS`` the rl-zoo3-style YAML files; ``PACKAGE_ROOT`` is the folder that
holds the ``agents`` package (the repository in a checkout), against which the
CLIs resolve paths such as ``agents/data/ppo/s1/model.zip``.
"""

from __future__ import annotations

from pathlib import Path

AGENTS = Path(__file__).resolve().parent.parent
PACKAGE_ROOT = AGENTS.parent
DATA = AGENTS / "data"
HYPERPARAMS = AGENTS / "hyperparams"
SHIPPED = DATA / "ppo/s1" / "model.zip"
