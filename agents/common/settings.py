"""The benchmark's settings: the env options of each of ``make run``'s runs, named once.

ServoTuning-v1 (``evaluate.py``'s runs, the Makefile's ``REALISTIC`` and ``SPREAD``):

* ``ideal``: the env's defaults, exact sensors and instant set-points;
* ``realistic``: the rig's sensors, the set-points motorised at 0.5 and 0.2 action
  units a second (``x0``, ``p_r``), and the relief valve sagging 6 % under an oscillating
  flow: ``sensors="rig"``, ``rate_limits=(0.5, 0.2)``, ``relief_sag=0.06``;
* ``spread``: the realistic setting on plants whose valves are not their dials,
  ``plant_spread="rig"`` (``servo_env.envs.spread``).

ServoTracking-v0 (``agents.benchmark.tracking``'s ``--sensors`` and ``--plant-spread``):
``ideal`` ({}), ``rig`` (``sensors="rig"``) and ``spread`` (``sensors="rig"``,
``plant_spread="rig"``).

The Makefile cannot import these; ``tests/test_settings.py`` parses its
``--env-kwargs`` strings with ``evaluate.py``'s own parser and holds them equal.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

_REALISTIC = {"sensors": "rig", "rate_limits": (0.5, 0.2), "relief_sag": 0.06}

TUNING: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "ideal": MappingProxyType({}),
        "realistic": MappingProxyType(_REALISTIC),
        "spread": MappingProxyType({**_REALISTIC, "plant_spread": "rig"}),
    }
)
TRACKING: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "ideal": MappingProxyType({}),
        "rig": MappingProxyType({"sensors": "rig"}),
        "spread": MappingProxyType({"sensors": "rig", "plant_spread": "rig"}),
    }
)


def _options(table: Mapping[str, Mapping[str, Any]], setting: str, what: str) -> dict[str, Any]:
    if setting not in table:
        raise ValueError(f"{what} setting must be one of {tuple(table)}; got {setting!r}")
    return dict(table[setting])


def options(setting: str) -> dict[str, Any]:
    """ServoTuning-v1's env options in ``setting`` (:data:`TUNING`'s names), a new dict."""
    return _options(TUNING, setting, "ServoTuning")


def tracking_options(setting: str) -> dict[str, Any]:
    """ServoTracking-v0's env options in ``setting`` (:data:`TRACKING`'s names), a new dict."""
    return _options(TRACKING, setting, "ServoTracking")
