"""The tracking reward: computed from the measured signals alone, as a rig's computer could.

Per control interval of ``m`` samples ``t_j``, with ``phi_ref(t_j) = v_i(t_j)`` the
reference (the command: the thesis's scaling gives a unit command a unit speed, and
the loop tends to ``phi = v_i`` as its gain grows) and ``phi_meas`` the tachometer's
reading through the env's sensor model (noise and ripple with the rig's sensors):

* ``"iae"`` (default): ``r = -mean_j |phi_ref - phi_meas| / error_scale - w travel``
* ``"ise"``: ``r = -mean_j (phi_ref - phi_meas)^2 / error_scale^2 - w travel``

``error_scale`` (default 0.01: one percent of full speed) sets the unit: a mean error
of 1 % costs 1 a step.  ``travel`` is the set-points' move this step in action
units (``(|du_x0| + |du_p_r|) / 2``) and ``w`` the ``travel_weight`` (default 0.1),
as in ServoTuning.  No atlas and no true condition enter: the reward is the
integral error a data logger on the rig's tachometer and command would record.
"""

from __future__ import annotations

import numpy as np

TRACKING_REWARDS = ("iae", "ise")


class TrackingReward:
    """``r`` of the module docstring for errors ``e = phi_ref - phi_meas`` ``(n, m)``."""

    def __init__(self, kind: str = "iae", error_scale: float = 0.01, travel_weight: float = 0.1):
        if kind not in TRACKING_REWARDS:
            raise ValueError(f"reward must be one of {list(TRACKING_REWARDS)}; got {kind!r}")
        self.kind = kind
        self.error_scale = float(error_scale)
        self.travel_weight = float(travel_weight)

    def error(self, e: np.ndarray) -> np.ndarray:
        """The interval's normalised error, ``mean |e| / s`` or ``mean e^2 / s^2``."""
        if self.kind == "iae":
            return np.abs(e).mean(axis=1) / self.error_scale
        return np.square(e).mean(axis=1) / self.error_scale**2

    def __call__(self, e: np.ndarray, travel: np.ndarray) -> np.ndarray:
        """``-error(e) - travel_weight * travel``, one per environment."""
        return -self.error(e) - self.travel_weight * travel

    def __repr__(self) -> str:
        """The reward's parameters."""
        return (
            f"TrackingReward({self.kind!r}, error_scale={self.error_scale:g}, "
            f"travel_weight={self.travel_weight:g})"
        )
