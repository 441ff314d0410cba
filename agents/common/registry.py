"""The tuners by name: the learning algorithms and the non-learned baselines.

``ALGOS``: what ``servo-train`` trains and ``servo-evaluate`` loads (``ALGO:PATH``);
``BASELINES``: the non-learned tuners ``servo-evaluate`` knows by name
(``agents.baselines``: controllers, receding, planner; and the conventional circuit).
"""

from __future__ import annotations

ALGOS = ("ppo", "sac", "recurrentppo")
BASELINES = (
    "conventional",
    "fixed",
    "zone-table",
    "zone-adaptive",
    "zone-adaptive-cd",
    "zone-mpc",
    "zone-oracle",
    "zone-oracle-mpc",
    "zone-planner",
)
