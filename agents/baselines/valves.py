"""On-line identification of the valves' calibration, for a plant that is not its model.

Under a plant spread (``servo_env.envs.spread``) the metering orifice opens to
``x0 k_x`` and the relief valve to ``p_r s k_p`` for the dials ``(x0, p_r)``, with
factors ``k = (k_x, k_p)`` that no model knows.  The outlet chamber's pressure names
them: while the spool feeds chamber 1 (the command stays positive on every shipped
scenario), its equation is

    dp2/dt* = (alpha/2) (-q2 + phi + (c_im/alpha)(p1 - p2) - (c_em/alpha) p2),
    q2 = sqrt2 x0 k_x s+(p2 - p_r s k_p)

(``servo_env.model.equations``: the rate is the plant core's own ``rhs_batch``, so
the orifice's law and its regularisation are the model's, not a copy).  Over one
control interval, sampled at ``t_0 .. t_m`` (the previous frame's last sample, then
the interval's ``m``), the integrated residual

    e_j(k) = p2_j - p2_0 - int_{t_0}^{t_j} dp2/dt*(k) dt*

(Simpson's rule, ``scipy.integrate.cumulative_simpson``: trapezoids at the env's
sampling, ``h`` = 0.87 ``t*`` against a resonance near ``w*`` 0.5, err by about
``(h w)^2 / 12``, 1.6 %, which would bias the factors by as much)

is zero at the true ``k`` (up to the sampling's quadrature and the sensors' noise).
:class:`ValveIdentifier` minimises ``sum e^2`` over every interval of the episode by
an iterated recursive Gauss-Newton (the iterated extended Kalman filter's update of a
constant): at each interval the new estimate minimises

    |e(k)|^2 + (k - k_prev)^T A (k - k_prev),

the interval's residuals plus everything before it, summed up in ``A``, by
:data:`ITERATIONS` Gauss-Newton steps relinearised at each iterate ``k_i`` (``J =
de/dk`` by forward differences through ``rhs_batch``)::

    k_{i+1} = (A + J^T J)^{-1} (J^T J k_i - J^T e(k_i) + A k_prev),

then ``A <- A + J^T J``; from ``k = (1, 1)`` with the prior ``A_0 = prior I`` (the
dials believed until the data say otherwise).  Each interval's ``e`` and ``J`` are
weighted by ``1 / max(mean e^2, RMS_FLOOR^2)`` at the iterate, its residuals' own scale
(sensor noise, or a transient the quadrature misses): an interval that fits badly says
little.  Relinearising matters where the relief valve is at the edge of opening: one
step from a poor linearisation, once summed into ``A``, would take the rest of the
episode to wear off.  The calibration is constant over an episode, so nothing is
forgotten.  The leakages are those of the identified oil temperature
(``oil.params_at_temperature``); the sag factor is the env's, at the identified input.
Where the relief valve stays shut (``p2`` below its opening) ``k_p`` gets no
information from the interval and ``A`` keeps the estimate where it was.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import cumulative_simpson

from servo_env.envs.interface import ActionMap, ObservationLayout
from servo_env.model.equations import rhs_batch
from servo_env.model.oil import params_at_temperature
from servo_env.model.packing import P2, P_PR, P_X0, pack_params
from servo_env.model.params import PlantParams
from servo_env.model.signals import pack_input

PRIOR = 1.0 / 0.1**2  # the dials' word, weighted residuals' units: a factor within 0.1 of 1
RMS_FLOOR = 1e-3  # p2 units: the quadrature's residual of a good interval, ideal sensors
STEP = 1e-6  # forward difference of the factors
K_RANGE = (0.5, 1.5)  # a factor is held in the spread's widest range (spread.D_MAX)
ITERATIONS = 3  # Gauss-Newton iterations an interval: its own linearisation, iterated


class ValveIdentifier:
    """Recursive Gauss-Newton estimates of ``(k_x, k_p)`` for ``n`` envs (module docstring).

    ``layout``, ``actions`` and ``dt_star`` the env's (``EnvInterface``); ``params`` the
    model's plant (the atlas's).  :meth:`update` takes each new observation with the
    condition identified for it; ``k`` ``(n, 2)`` holds the estimates, ``info`` the
    accumulated ``A``.
    """

    def __init__(
        self,
        n: int,
        layout: ObservationLayout,
        actions: ActionMap,
        dt_star: float,
        params: PlantParams | None = None,
        prior: float = PRIOR,
    ):
        if not (isinstance(prior, int | float) and prior > 0):
            raise ValueError(f"prior must be a number > 0; got {prior!r}")
        self.n, self.layout, self.actions = int(n), layout, actions
        self.m = layout.n_samples
        self.h = float(dt_star) / self.m
        self.params = PlantParams() if params is None else params
        self.prior = float(prior)
        self.k = np.ones((self.n, 2))
        self.info = np.repeat(self.prior * np.eye(2)[None], self.n, axis=0)
        self._last = np.full((self.n, 3), np.nan)  # the previous frame's last phi, p1, p2

    def reset(self, mask) -> None:
        """Back to the dials' word (``k = 1``) where ``mask`` is true: a new episode."""
        mask = np.asarray(mask, bool)
        self.k[mask] = 1.0
        self.info[mask] = self.prior * np.eye(2)
        self._last[mask] = np.nan

    def _rows(self, y, x0, temperature):
        """Parameter and input rows ``(n (m + 1), .)`` of the samples ``y``, dials unset."""
        n, w = y.shape[:2]
        pp = params_at_temperature(np.repeat(temperature, w), self.params)
        prm = pack_params(n * w, pp, config="new", x0=np.repeat(x0, w), p_r=0.0)
        inp = pack_input(n * w, kind="const", v_off=y[..., 0].reshape(-1), v_amp=0.0)
        return prm, inp

    @staticmethod
    def _rates(rows, y, x0, p_eff, k) -> np.ndarray:
        """``dp2/dt*`` ``(n, m + 1)`` at samples ``y`` ``(n, m + 1, 4)`` for factors ``k``.

        ``rows`` are :meth:`_rows`'s; the valves' openings ``x0 k_x`` and ``p_eff k_p`` are
        written into a copy of the parameter rows.
        """
        n, w = y.shape[:2]
        prm, inp = rows
        prm = prm.copy()
        prm[:, P_X0] = np.repeat(x0 * k[:, 0], w)
        prm[:, P_PR] = np.repeat(np.clip(p_eff * k[:, 1], 0.0, 0.999), w)
        flat = y.reshape(-1, 4)
        return rhs_batch(np.zeros(n * w), flat, prm, inp, np.ones(n * w))[:, P2].reshape(n, w)

    def update(self, obs: np.ndarray, temperature, v_amp) -> np.ndarray:
        """The iterated update on the interval of ``obs`` ``(n, frame)``; ``k`` ``(n, 2)``.

        ``temperature`` and ``v_amp`` ``(n,)``: the condition identified for the interval
        (the leakages' oil, the relief sag's flow).  The first frame of an episode only
        starts the integral (its interval has no sample before it).
        """
        obs = np.asarray(obs, float)
        if obs.shape != (self.n, self.layout.frame_size):
            raise ValueError(
                f"obs must have shape ({self.n}, {self.layout.frame_size}); got {obs.shape}"
            )
        sig = self.layout.decode(obs)
        phi, p1, p2, cmd = (np.asarray(sig[q], float) for q in ("phi", "p1", "p2", "cmd"))
        ready = np.isfinite(self._last[:, 0])
        last = np.where(ready[:, None], self._last, np.stack([phi[:, 0], p1[:, 0], p2[:, 0]], 1))
        self._last = np.stack([phi[:, -1], p1[:, -1], p2[:, -1]], 1)
        if not ready.any():
            return self.k
        u = sig["u"]
        x0 = self.actions.x0(u[:, 0])
        p_eff = self.actions.p_r(u[:, 1]) * self.actions.sag_factor(np.asarray(v_amp, float))
        # samples t_0 .. t_m: the previous frame's last, then this interval's; the spool's
        # position does not enter chamber 2's equation on this route, the command stands in
        y = np.stack(
            [
                np.concatenate([cmd[:, :1], cmd], 1),
                np.concatenate([last[:, 1:2], p1], 1),
                np.concatenate([last[:, 2:3], p2], 1),
                np.concatenate([last[:, 0:1], phi], 1),
            ],
            axis=-1,
        )
        temperature = np.asarray(temperature, float)
        k, it = self.k, self.k.copy()

        rows = self._rows(y, x0, temperature)

        def residual(kk):
            r = self._rates(rows, y, x0, p_eff, kk)
            return y[:, 1:, 2] - y[:, :1, 2] - cumulative_simpson(r, dx=self.h, axis=1)

        for _ in range(ITERATIONS):
            e = residual(it)
            # each interval's residuals in units of their own scale (noise, or a transient
            # the quadrature misses): an interval that fits badly says little
            w = 1.0 / np.maximum(np.mean(e**2, axis=1), RMS_FLOOR**2)
            jac = np.empty((*e.shape, 2))
            for j in range(2):
                dk = it.copy()
                dk[:, j] += STEP
                jac[..., j] = (residual(dk) - e) / STEP
            jtj = w[:, None, None] * np.einsum("nji,njk->nik", jac, jac)
            rhs = (
                np.einsum("nik,nk->ni", jtj, it)
                - w[:, None] * np.einsum("nji,nj->ni", jac, e)
                + np.einsum("nik,nk->ni", self.info, k)
            )
            it = np.clip(np.linalg.solve(self.info + jtj, rhs[..., None])[..., 0], *K_RANGE)
        ok = ready & np.isfinite(it).all(axis=1)
        self.k = np.where(ok[:, None], it, k)
        self.info = np.where(ok[:, None, None], self.info + jtj, self.info)
        return self.k
