"""On-line identification of the full operating condition from ServoTuning-v0 observations.

The thesis's on-line computer needs the condition the zone depends on: the input
``(v_off, v_amp)``, the load ``t_l`` and -- through the oil's viscosity -- the oil
temperature ``T``.  :class:`ConditionIdentifier` gets all four from the last
``window`` control intervals of observed speed ``phi``, pressures ``p1``, ``p2`` and
command ``v_i`` (``m`` samples per interval, spacing ``h`` in ``t*``):

* **input**: ``v_off = (max v_i + min v_i) / 2``, ``v_amp = (max v_i - min v_i) / 2``
  (as ``estimator.ConditionEstimator``);
* **load and damping**, from the motor's torque balance
  ``alpha dphi/dt* = p1 - p2 - gamma phi - t_l`` (``alpha`` is the rig's inertia
  factor, which the oil does not move), integrated from the window's first sample
  ``0`` to each sample ``k`` (trapezoids) so that no derivative of a noisy signal is
  taken::

      alpha (phi_k - phi_0) - int_0^k (p1 - p2) dt*  =  c - gamma int_0^k phi dt* - t_l t_k

  a linear least-squares problem in ``(c, gamma, t_l)`` per environment; the
  intercept ``c`` absorbs the noise of the reference sample ``phi_0``.  The input
  keeps ``phi`` moving, which is what separates ``gamma phi`` from ``t_l``;
* **oil temperature**, from ``gamma = gamma_nom nu(T) / nu(T_nom)`` (``oil.py``,
  ASTM D341), inverted by bisection on the atlas's temperature range;
* **leakage cross-check** (:meth:`leakage_scale`): the inlet chamber's pressure
  equation, evaluated through the plant core's own right-hand side
  (``plant.rhs_batch``, with the spool ``x_v`` rebuilt from the command through its
  first-order lag), gives the leakage's scale ``s`` relative to nominal; laminar
  leakage goes as ``1 / nu``, so ``s`` names a temperature of its own that should
  agree with the damping's.

Windows that straddle a condition jump give a blend of both conditions until the
jump leaves the window (``window`` intervals later); ``tests/test_agents.py`` and
``evaluate.py`` measure the errors per channel on held-out episodes.
"""

from __future__ import annotations

import numpy as np

from servo_env.envs.single import (
    CMD_CENTRE,
    CMD_SCALE,
    P_CENTRE,
    P_SCALE,
    PHI_CENTRE,
    PHI_SCALE,
)
from servo_env.model.oil import T_NOMINAL, viscosity_ratio
from servo_env.model.params import PlantParams


def temperature_from_ratio(r, t_range=(30.0, 60.0), iters: int = 48) -> np.ndarray:
    """Oil temperature ``T`` with ``nu(T) / nu(T_nom) = r``, clipped to ``t_range``.

    ``viscosity_ratio`` falls monotonically with ``T``; bisection on ``t_range``
    (48 halvings: far below 1e-9 degC) works on whole arrays at once.
    """
    r = np.asarray(r, float)
    lo = np.full(r.shape, float(t_range[0]))
    hi = np.full(r.shape, float(t_range[1]))
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        warmer = viscosity_ratio(mid) > r  # still too viscous: the oil is hotter than mid
        lo = np.where(warmer, mid, lo)
        hi = np.where(warmer, hi, mid)
    return 0.5 * (lo + hi)


class ConditionIdentifier:
    """Sliding-window identifier of ``(v_off, v_amp, t_l, temperature)`` for ``n`` envs."""

    def __init__(self, n: int, n_samples: int, dt_star: float, window: int = 4,
                 params: PlantParams | None = None, t_range=(30.0, 60.0)):
        if not (isinstance(window, int) and window >= 1):
            raise ValueError(f"window must be an int >= 1 interval; got {window!r}")
        self.n, self.m, self.window = n, n_samples, window
        self.h = dt_star / n_samples
        p = PlantParams() if params is None else params
        self.params = p
        self.alpha, self.gamma_nom = float(p.alpha), float(p.gamma)
        self.t_range = tuple(float(v) for v in t_range)
        w = window * n_samples
        self.buf = np.zeros((4, n, w))  # phi, p1, p2, cmd
        self.count = np.zeros(n, dtype=int)

    def reset(self, mask) -> None:
        """Forget the history of the environments where ``mask`` is true."""
        self.count[np.asarray(mask, bool)] = 0

    def push(self, obs: np.ndarray) -> None:
        """Take one observation ``(n, obs_dim)`` into the window."""
        m = self.m
        obs = np.asarray(obs, dtype=float)
        new = (obs[:, 0:m] * PHI_SCALE + PHI_CENTRE, obs[:, m:2 * m] * P_SCALE + P_CENTRE,
               obs[:, 2 * m:3 * m] * P_SCALE + P_CENTRE,
               obs[:, 3 * m:4 * m] * CMD_SCALE + CMD_CENTRE)
        self.buf[:, :, :-m] = self.buf[:, :, m:]
        for q in range(4):
            self.buf[q, :, -m:] = new[q]
        self.count = np.minimum(self.count + m, self.buf.shape[2])

    def update(self, obs: np.ndarray) -> dict:
        """:meth:`push` one observation, then return :meth:`estimate`."""
        self.push(obs)
        return self.estimate()

    def _valid(self):
        w = self.buf.shape[2]
        return np.arange(w)[None, :] >= (w - self.count)[:, None]

    def _cumtrapz(self, x, valid):
        """``int_0^k x dt*`` from each env's first valid sample (0 before it)."""
        xz = np.where(valid, x, 0.0)
        seg = 0.5 * self.h * (xz[:, 1:] + xz[:, :-1]) * valid[:, :-1]
        return np.concatenate([np.zeros((len(x), 1)), np.cumsum(seg, axis=1)], axis=1)

    def _lstsq(self, cols, y, valid):
        """Per-env least squares ``y ~ cols @ beta`` over the valid samples; ``(n, k)``."""
        A = np.stack(cols, axis=-1) * valid[..., None]
        b = y * valid
        ata = np.einsum("nwi,nwj->nij", A, A)
        atb = np.einsum("nwi,nw->ni", A, b)
        # Too few samples (just after a reset) make ata singular: regularise slightly so
        # the solve is defined; those envs fall back to nominal below.
        ata += 1e-12 * np.eye(A.shape[-1])[None]
        return np.linalg.solve(ata, atb[..., None])[..., 0]

    def estimate(self) -> dict:
        """Estimates (arrays ``(n,)``): ``v_off``, ``v_amp``, ``t_l``, ``gamma``, ``temperature``.

        An env with fewer than two intervals of history keeps nominal ``gamma`` and
        ``temperature`` and the load from the nominal torque balance.
        """
        phi, p1, p2, cmd = self.buf
        valid = self._valid()
        first = self.buf.shape[2] - self.count
        rows = np.arange(self.n)
        big = np.where(valid, cmd, -np.inf).max(axis=1)
        small = np.where(valid, cmd, np.inf).min(axis=1)
        t = (np.arange(self.buf.shape[2])[None, :] - first[:, None]) * self.h
        y = self.alpha * (phi - phi[rows, first][:, None]) - self._cumtrapz(p1 - p2, valid)
        i_phi = self._cumtrapz(phi, valid)
        c, neg_gamma, neg_tl = self._lstsq([np.ones_like(t), i_phi, t], y, valid).T
        gamma, t_l = -neg_gamma, -neg_tl
        enough = self.count >= 2 * self.m
        lo, hi = (float(viscosity_ratio(T)) for T in self.t_range[::-1])
        ratio = np.clip(gamma / self.gamma_nom, lo, hi)
        temperature = np.where(enough, temperature_from_ratio(ratio, self.t_range), T_NOMINAL)
        gamma = np.where(enough, self.gamma_nom * viscosity_ratio(temperature), self.gamma_nom)
        # With gamma pinned to its clipped value, the load is the torque balance's mean.
        span = np.maximum(t[rows, -1], self.h)
        tl_nom = (-y[:, -1] - gamma * i_phi[:, -1]) / span
        t_l = np.where(enough, t_l, tl_nom)
        return {"v_off": 0.5 * (big + small), "v_amp": 0.5 * (big - small),
                "t_l": np.maximum(t_l, 0.0), "gamma": gamma, "temperature": temperature}

    def leakage_scale(self, x0, p_r) -> dict:
        """Leakage scale ``s`` (1 at the nominal oil) and the temperature it implies.

        From the inlet chamber's equation through ``plant.rhs_batch``: with ``r_0`` the
        rate without leakage and ``L`` the nominal leakage's contribution (the rates with
        and without the nominal ``c_im``, ``c_em``), ``p1_k - p1_0 - int r_0 = c - s int L``,
        least squares over the window.  ``x0``, ``p_r``: the applied tuning per env
        (the return orifice sets nothing in chamber 1 while the spool is open, but
        the core needs a full parameter row).
        """
        from servo_env.model.plant import pack_params, rhs_batch
        from servo_env.model.signals import pack_input

        phi, p1, p2, cmd = self.buf
        valid = self._valid()
        n, w = phi.shape
        first = w - self.count
        # Spool from the command through dx_v/dt* = (i - x_v) / tau_v, piecewise-linear i.
        tau = float(self.params.tau_v)
        e = np.exp(-self.h / tau)
        g = tau / self.h * (1 - e)
        xv = np.empty_like(cmd)
        xv[:, 0] = cmd[:, 0]
        for k in range(1, w):
            xv[:, k] = (e * xv[:, k - 1] + (1 - g) * cmd[:, k] + (g - e) * cmd[:, k - 1])
            restart = first == k
            xv[restart, k] = cmd[restart, k]
        y = np.stack([xv, p1, p2, phi], axis=-1).reshape(-1, 4)
        pp = self.params
        rows = dict(config="new", x0=np.repeat(np.asarray(x0, float), w),
                    p_r=np.repeat(np.asarray(p_r, float), w))
        full = pack_params(n * w, pp, **rows)
        dry = pack_params(n * w, pp.replace(c_im=0.0, c_em=0.0), **rows)
        inp = pack_input(n * w, kind="const", v_off=cmd.reshape(-1), v_amp=0.0)
        route = np.ones(n * w)
        r0 = rhs_batch(np.zeros(n * w), y, dry, inp, route)[:, 1].reshape(n, w)
        leak = r0 - rhs_batch(np.zeros(n * w), y, full, inp, route)[:, 1].reshape(n, w)
        rows_ = np.arange(n)
        lhs = p1 - p1[rows_, first][:, None] - self._cumtrapz(r0, valid)
        _, neg_s = self._lstsq([np.ones_like(p1), self._cumtrapz(leak, valid)], lhs, valid).T
        s = -neg_s
        lo, hi = (1.0 / float(viscosity_ratio(T)) for T in self.t_range)
        temperature = temperature_from_ratio(1.0 / np.clip(s, lo, hi), self.t_range)
        return {"scale": s, "temperature": temperature}
