"""What ServoTuning-v0 shows the tuner and the user: observation scaling and info keys.

An observation element is ``(value - centre) / scale`` (the env's docstring has the
table); the core's info is a dict of per-environment arrays, which
:func:`info_dicts` turns into the single env's nested dicts.
"""

from __future__ import annotations

import numpy as np

# Observation normalisation: element = (value - centre) / scale.
PHI_CENTRE, PHI_SCALE = 0.25, 0.25  # speed phi in [0, 0.5] -> [-1, 1]
P_CENTRE, P_SCALE = 0.5, 0.5  # pressure p in [0, 1] -> [-1, 1]
CMD_CENTRE, CMD_SCALE = 0.2, 0.25  # command i in [-0.05, 0.45] -> [-1, 1]
T_SCALE = 15.0  # temperature (T - 45) / 15: 30-60 degC -> [-1, 1]
OBS_BOUND = 10.0  # observations are clipped to [-10, 10] (never reached by default)

INFO_CONDITION = ("v_off", "v_amp", "t_l", "temperature")
INFO_TUNING = ("x0", "p_r", "p_r_effective")
INFO_FLAT = ("in_zone", "gain_advantage_db", "peak_margin_db", "zone_margin_db", "travel",
             "action_clipped", "n_clipped", "time", "step")


def info_dicts(info: dict) -> list[dict]:
    """Per-environment info dicts from the core's info arrays.

    Keys: ``in_zone``, ``gain_advantage_db``, ``peak_margin_db``,
    ``zone_margin_db``, ``travel``, ``action_clipped`` (components clipped this
    step), ``n_clipped`` (this episode), ``time`` (s), ``step``, and two dicts:
    ``condition`` (``v_off``, ``v_amp``, ``t_l``, ``temperature``) and ``tuning``
    (``x0``, ``p_r``, ``p_r_effective``).
    """
    cols = {k: np.asarray(v).tolist() for k, v in info.items()}
    n = len(cols["in_zone"])
    return [{**{k: cols[k][b] for k in INFO_FLAT},
             "condition": {k: cols[k][b] for k in INFO_CONDITION},
             "tuning": {k: cols[k][b] for k in INFO_TUNING}} for b in range(n)]
