"""Estimate the operating condition from servo_env/ServoTuning-v1 observations alone.

The zone-table controller needs ``(v_off, v_amp, t_l)``; the observation holds,
per control interval, ``m`` samples of speed ``phi``, pressures ``p1``, ``p2`` and
the command ``v_i`` (``servo_env.envs.single``, normalised; undone here).  Over a
sliding window of the last ``window`` intervals (default 4, 0.4 s of rig time,
``t*`` 55, at least one input cycle for ``w* >= 0.11``):

* **input**: ``v_off = (max v_i + min v_i) / 2``, ``v_amp = (max v_i - min v_i) / 2``
  -- exact for sine and square commands once the window holds the crests, and
  blind to the waveform;
* **load**, from the motor's torque balance ``alpha dphi/dt* = p1 - p2 - gamma phi - t_l``
  averaged over the window:
  ``t_l = mean(p1 - p2 - gamma phi) - alpha (phi_last - phi_first) / T_window``,
  with the *nominal* plant's ``alpha`` and ``gamma`` (what a table made from the
  nominal master graphs assumes; under oil drift ``gamma`` is off and so is
  ``t_l``, which is part of what the oracle comparison measures).

A window is partly filled at the start of an episode (the estimate uses what it
has).  ``tests/test_agents.py`` measures the estimator's error on held-out
episodes.
"""

from __future__ import annotations

import numpy as np

from servo_env.envs.interface import ObservationLayout
from servo_env.model.params import PlantParams


class ConditionEstimator:
    """Sliding-window estimator of ``(v_off, v_amp, t_l)`` for ``n`` environments."""

    def __init__(
        self,
        n: int,
        layout: ObservationLayout,
        dt_star: float,
        window: int = 4,
        params: PlantParams | None = None,
    ):
        if window < 1:
            raise ValueError(f"window must be >= 1 interval; got {window}")
        n_samples = layout.n_samples
        self.n, self.m, self.window, self.layout = n, n_samples, window, layout
        self.dt_s = dt_star / n_samples  # t* between samples
        p = PlantParams() if params is None else params
        self.alpha, self.gamma = float(p.alpha), float(p.gamma)
        w = window * n_samples
        self.cmd = np.zeros((n, w))
        self.phi = np.zeros((n, w))
        self.torque = np.zeros((n, w))  # p1 - p2 - gamma phi
        self.count = np.zeros(n, dtype=int)  # samples held, up to w

    def reset(self, mask) -> None:
        """Forget the history of the environments where ``mask`` is true."""
        self.count[np.asarray(mask, bool)] = 0

    def update(self, obs: np.ndarray) -> dict:
        """Take one observation ``(n, obs_dim)``; return the estimates (arrays ``(n,)``)."""
        m = self.m
        sig = self.layout.decode(np.asarray(obs, dtype=float))
        phi, p1, p2, cmd = sig["phi"], sig["p1"], sig["p2"], sig["cmd"]
        for buf, new in (
            (self.cmd, cmd),
            (self.phi, phi),
            (self.torque, p1 - p2 - self.gamma * phi),
        ):
            buf[:, :-m] = buf[:, m:]
            buf[:, -m:] = new
        w = self.cmd.shape[1]
        self.count = np.minimum(self.count + m, w)
        valid = np.arange(w)[None, :] >= (w - self.count)[:, None]
        big = np.where(valid, self.cmd, -np.inf).max(axis=1)
        small = np.where(valid, self.cmd, np.inf).min(axis=1)
        k = self.count
        first = self.phi[np.arange(self.n), w - k]
        span = np.maximum(k - 1, 1) * self.dt_s
        mean_torque = np.where(valid, self.torque, 0.0).sum(axis=1) / k
        t_l = mean_torque - self.alpha * (self.phi[:, -1] - first) / span
        return {
            "v_off": 0.5 * (big + small),
            "v_amp": 0.5 * (big - small),
            "t_l": np.maximum(t_l, 0.0),
        }
