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
  averaged over the window's ``k`` samples::

      t_l = mean(p1 - p2 - gamma phi) - alpha (phi_last - phi_first) / ((k - 1) h)

  with the *nominal* plant's ``alpha`` and ``gamma`` (what a table made from the
  nominal master graphs assumes; under oil drift ``gamma`` is off and so is
  ``t_l``, which is part of what the oracle comparison measures).  The mean is the
  rectangle rule over ``k h`` while the inertia term spans ``(k - 1) h``; the
  trapezoids of ``agents.baselines.torque_balance.load_at_damping`` would be
  consistent, but they move the benchmark's ``zone-table`` numbers (mean episode
  reward on the test scenarios -3.51 -> -3.37), so that change waits for a re-run of
  its own.

A window is partly filled at the start of an episode (the estimate uses what it
has).  :class:`ConditionEstimator` also holds the window that
``agents.baselines.identification.ConditionIdentifier`` identifies over.
``tests/test_agents.py`` measures the estimator's error on held-out episodes.
"""

from __future__ import annotations

import numpy as np

from servo_env.envs.interface import ObservationLayout
from servo_env.model.params import PlantParams


class ConditionEstimator:
    """Sliding-window estimator of ``(v_off, v_amp, t_l)`` for ``n`` environments.

    ``buf`` holds the last ``window`` intervals of ``(phi, p1, p2, cmd)``, ``(4, n, w)``
    with ``w = window m``, newest last; ``count`` the samples of each env's window
    that are its own (up to ``w``), ``h`` the samples' spacing in ``t*``.
    """

    def __init__(
        self,
        n: int,
        layout: ObservationLayout,
        dt_star: float,
        window: int = 4,
        params: PlantParams | None = None,
    ):
        if not (isinstance(window, int) and window >= 1):
            raise ValueError(f"window must be an int >= 1 interval; got {window!r}")
        n_samples = layout.n_samples
        self.n, self.m, self.window, self.layout = n, n_samples, window, layout
        self.h = dt_star / n_samples
        p = PlantParams() if params is None else params
        self.params = p
        self.alpha, self.gamma_nom = float(p.alpha), float(p.gamma)
        self.buf = np.zeros((4, n, window * n_samples))  # phi, p1, p2, cmd
        self.count = np.zeros(n, dtype=int)

    def reset(self, mask) -> None:
        """Forget the history of the environments where ``mask`` is true."""
        self.count[np.asarray(mask, bool)] = 0

    def push(self, obs: np.ndarray) -> None:
        """Take one observation ``(n, obs_dim)`` into the window."""
        m = self.m
        sig = self.layout.decode(np.asarray(obs, dtype=float))
        new = (sig["phi"], sig["p1"], sig["p2"], sig["cmd"])
        self.buf[:, :, :-m] = self.buf[:, :, m:]
        for q in range(4):
            self.buf[q, :, -m:] = new[q]
        self.count = np.minimum(self.count + m, self.buf.shape[2])

    def update(self, obs: np.ndarray) -> dict:
        """:meth:`push` one observation, then return :meth:`estimate`."""
        self.push(obs)
        return self.estimate()

    def _valid(self) -> np.ndarray:
        """``(n, w)`` bool: the samples of each env's window that are its own."""
        w = self.buf.shape[2]
        return np.arange(w)[None, :] >= (w - self.count)[:, None]

    def _envelope(self, valid) -> tuple[np.ndarray, np.ndarray]:
        """``(v_off, v_amp)`` ``(n,)`` from the command's extremes over the valid samples."""
        cmd = self.buf[3]
        big = np.where(valid, cmd, -np.inf).max(axis=1)
        small = np.where(valid, cmd, np.inf).min(axis=1)
        return 0.5 * (big + small), 0.5 * (big - small)

    def estimate(self) -> dict:
        """Estimates (arrays ``(n,)``): ``v_off``, ``v_amp`` and ``t_l`` (module docstring)."""
        phi, p1, p2, _ = self.buf
        valid = self._valid()
        k = self.count
        first = phi[np.arange(self.n), self.buf.shape[2] - k]
        span = np.maximum(k - 1, 1) * self.h
        mean_torque = np.where(valid, p1 - p2 - self.gamma_nom * phi, 0.0).sum(axis=1) / k
        t_l = mean_torque - self.alpha * (phi[:, -1] - first) / span
        v_off, v_amp = self._envelope(valid)
        return {"v_off": v_off, "v_amp": v_amp, "t_l": np.maximum(t_l, 0.0)}
