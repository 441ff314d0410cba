"""Tuners of servo_env/ServoTracking-v0 that need no learning.

* ``fixed``: the thesis's five turns at 100 psi (``x0`` 0.379, ``p_r`` 0.1), held.
* ``settling-table``: the settling-time optimiser's tuning at the nominal condition
  (``analysis.settling.optimise`` at the rig's load and the env's ``eps``), held: the
  thesis's method, a table computed off line, carried to the closed loop.
* ``settling-map-oracle``: the optimiser's load x back-pressure map looked up at the
  *true* load each step (the row nearest ``info["condition"]["t_l"]``, its
  best-settling cell): privileged, a simulator's yardstick, not a rig's tuner.

The conventional circuit in the same loop is the env with ``circuit="conventional"``
(``agents.benchmark.tracking``).  Each tuner maps ``(obs, info)`` of a batch to
actions through the env's one action map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servo_env.analysis.settling import optimise, settling_map

NOMINAL = (0.379, 0.1)


@dataclass
class HeldTuning:
    """One tuning ``(x0, p_r)`` for every environment and step."""

    x0: float
    p_r: float

    def __call__(self, interface, obs: np.ndarray, info: dict) -> np.ndarray:
        """The held tuning's action, for each row of ``obs``."""
        u = interface.actions.action(self.x0, self.p_r)
        return np.broadcast_to(u, (len(obs), 2)).astype(np.float32)


def settling_table(eps: float) -> HeldTuning:
    """The optimiser's tuning at the rig's load (module docstring)."""
    opt = optimise(0.058, eps)["optimum"]
    if opt is None:
        raise RuntimeError(f"the settling optimiser found no feasible tuning at eps {eps:g}")
    return HeldTuning(opt["x0"], opt["p_r"])


class SettlingMapOracle:
    """The map's best cell at the true load (module docstring); privileged."""

    def __init__(self, eps: float, t_l_values=(0.0, 0.058, 0.116, 0.174, 0.232)):
        m = settling_map(t_l_values=t_l_values, eps=eps)
        self.t_l = np.asarray(t_l_values, float)
        best = []
        for t in t_l_values:
            cells = [c for c in m["cells"] if c["t_l"] == t and c["t_s"] is not None]
            c = min(cells, key=lambda c: c["t_s"]) if cells else None
            best.append(NOMINAL if c is None else (c["x0"], c["p_r"]))
        self.tunings = np.asarray(best, float)

    def __call__(self, interface, obs: np.ndarray, info: dict) -> np.ndarray:
        """Each environment's action: the cell of the load nearest its true load."""
        t_l = np.asarray(info["condition"]["t_l"], float)
        k = np.abs(t_l[:, None] - self.t_l[None, :]).argmin(axis=1)
        x0, p_r = self.tunings[k].T
        return np.asarray(interface.actions.action(x0, p_r), np.float32).reshape(-1, 2)
