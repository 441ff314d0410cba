"""On-line identification of the full operating condition from ServoTuning-v1 observations.

The thesis's on-line computer needs the condition the zone depends on: the input
``(v_off, v_amp)``, the load ``t_l`` and -- through the oil's viscosity -- the oil
temperature ``T``.  :class:`ConditionIdentifier` gets all four from the last
``window`` control intervals of observed speed ``phi``, pressures ``p1``, ``p2`` and
command ``v_i`` (``m`` samples per interval, spacing ``h`` in ``t*``):

* **input**: ``v_off = (max v_i + min v_i) / 2``, ``v_amp = (max v_i - min v_i) / 2``
  (as ``estimator.ConditionEstimator``); with ``input_fit``, a least-squares fit of the
  command's sine and ramps (``agents.baselines.input_fit.SineFit``) where it holds,
  which names the input at the coming interval's middle (the ramps extrapolated) instead
  of the window's blend;
* **load and damping**, from the motor's torque balance
  ``alpha dphi/dt* = p1 - p2 - gamma phi - t_l`` (``alpha`` is the rig's inertia
  factor, which the oil does not move), integrated over the window and solved by
  least squares (``agents.baselines.torque_balance``).  The input keeps ``phi``
  moving, which is what separates ``gamma phi`` from ``t_l``.  With ``load_ramp`` the
  load may ramp over the window (``t_l0 + b t*``), and the estimate is the ramp
  extrapolated to the coming interval's middle, ``t_l(t_end) + b dt* / 2``, where the
  env scores the tuning;
* **oil temperature**, from ``gamma = gamma_nom nu(T) / nu(T_nom)`` (``oil.py``,
  ASTM D341), inverted by bisection on the atlas's temperature range;
* **leakage cross-check** (:meth:`leakage_scale`): the inlet chamber's pressure
  equation, evaluated through the plant core's own right-hand side
  (``equations.rhs_batch``, with the spool ``x_v`` rebuilt from the command through the
  core's own spool rate, :func:`spool_from_command`), gives the leakage's scale ``s``
  relative to nominal; laminar leakage goes as ``1 / nu``, so ``s`` names a temperature
  of its own that should agree with the damping's.

Windows that straddle a condition jump give a blend of both conditions until the
jump leaves the window (``window`` intervals later); ``tests/test_agents.py`` and
``evaluate.py`` measure the errors per channel on held-out episodes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from agents.baselines.estimator import ConditionEstimator
from agents.baselines.input_fit import SineFit
from agents.baselines.torque_balance import (
    cumtrapz,
    integrated,
    load_at_damping,
    lstsq,
    torque_balance,
)
from servo_env.envs.interface import EnvInterface, ObservationLayout
from servo_env.model.oil import T_NOMINAL, viscosity_ratio
from servo_env.model.params import PlantParams

if TYPE_CHECKING:
    from servo_env.atlas.atlas import Atlas

RIDGE = 1e-12  # of the torque balance's normal equations, in float64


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


class ConditionIdentifier(ConditionEstimator):
    """Sliding-window identifier of ``(v_off, v_amp, t_l, temperature)`` for ``n`` envs.

    The window (``buf``, ``count``, :meth:`push`) is :class:`ConditionEstimator`'s.
    """

    def __init__(
        self,
        n: int,
        layout: ObservationLayout,
        dt_star: float,
        window: int = 4,
        params: PlantParams | None = None,
        t_range=(30.0, 60.0),
        input_fit: bool = False,
        load_ramp: bool = False,
    ):
        super().__init__(n, layout, dt_star, window, params)
        self.t_range = tuple(float(v) for v in t_range)
        if not isinstance(input_fit, bool):
            raise ValueError(f"input_fit must be True or False; got {input_fit!r}")
        self.sine = SineFit(self.h, self.m) if input_fit else None
        if not isinstance(load_ramp, bool):
            raise ValueError(f"load_ramp must be True or False; got {load_ramp!r}")
        self.load_ramp = load_ramp
        self.w_hint = np.full(n, np.nan)  # the input frequency each env's last fit found

    def reset(self, mask) -> None:
        """Forget the history of the environments where ``mask`` is true."""
        super().reset(mask)
        self.w_hint[np.asarray(mask, bool)] = np.nan

    def estimate(self) -> dict:
        """Estimates (arrays ``(n,)``): ``v_off``, ``v_amp``, ``t_l``, ``gamma``, ``temperature``.

        An env with fewer than two intervals of history keeps nominal ``gamma`` and
        ``temperature`` and the load from the nominal torque balance.
        """
        phi, p1, p2, cmd = self.buf
        valid = self._valid()
        first = self.buf.shape[2] - self.count
        # Too few samples (just after a reset) make the normal equations singular: the
        # ridge keeps the solve defined; those envs fall back to nominal below.
        tb = torque_balance(phi, p1, p2, self.h, self.alpha, RIDGE, valid, first, self.load_ramp)
        gamma, t_l = tb["gamma"], tb["t_l"]
        if self.load_ramp:  # to the middle of the interval the action will run over
            t_l = t_l + tb["t_l_rate"] * (0.5 * self.m * self.h)
        enough = self.count >= 2 * self.m
        lo, hi = (float(viscosity_ratio(T)) for T in self.t_range[::-1])
        ratio = np.clip(gamma / self.gamma_nom, lo, hi)
        temperature = np.where(enough, temperature_from_ratio(ratio, self.t_range), T_NOMINAL)
        gamma = np.where(enough, self.gamma_nom * viscosity_ratio(temperature), self.gamma_nom)
        # Too early to trust the fit's damping: the load is the balance's at the nominal one.
        t_l = np.where(enough, t_l, load_at_damping(tb, gamma, self.h))
        v_off, v_amp = self._envelope(valid)
        if self.sine is not None:
            fit = self.sine.fit(cmd, valid, self.w_hint)
            self.w_hint = np.where(fit["ok"], fit["w"], self.w_hint)
            v_off = np.where(fit["ok"], fit["v_off"], v_off)
            v_amp = np.where(fit["ok"], fit["v_amp"], v_amp)
        return {
            "v_off": v_off,
            "v_amp": v_amp,
            "t_l": np.maximum(t_l, 0.0),
            "gamma": gamma,
            "temperature": temperature,
        }

    def leakage_scale(self, x0, p_r) -> dict:
        """Leakage scale ``s`` (1 at the nominal oil) and the temperature it implies.

        From the inlet chamber's equation through ``equations.rhs_batch``: with ``r_0`` the
        rate without leakage and ``L`` the nominal leakage's contribution (the rates with
        and without the nominal ``c_im``, ``c_em``), ``p1_k - p1_0 - int r_0 = c - s int L``,
        least squares over the window.  The spool ``x_v``, which the observation lacks,
        is :func:`spool_from_command`'s.  ``x0``, ``p_r``: the applied tuning per env
        (the return orifice sets nothing in chamber 1 while the spool is open, but
        the core needs a full parameter row).
        """
        from servo_env.model.equations import rhs_batch
        from servo_env.model.packing import pack_params
        from servo_env.model.signals import pack_input

        phi, p1, p2, cmd = self.buf
        valid = self._valid()
        n, w = phi.shape
        first = w - self.count
        pp = self.params
        rows = dict(
            config="new",
            x0=np.repeat(np.asarray(x0, float), w),
            p_r=np.repeat(np.asarray(p_r, float), w),
        )
        full = pack_params(n * w, pp, **rows)
        dry = pack_params(n * w, pp.replace(c_im=0.0, c_em=0.0), **rows)
        inp = pack_input(n * w, kind="const", v_off=cmd.reshape(-1), v_amp=0.0)
        xv = spool_from_command(self.buf, first, self.h, float(pp.tau_v), full, inp)
        y = np.stack([xv, p1, p2, phi], axis=-1).reshape(-1, 4)
        route = np.ones(n * w)
        r0 = rhs_batch(np.zeros(n * w), y, dry, inp, route)[:, 1].reshape(n, w)
        leak = r0 - rhs_batch(np.zeros(n * w), y, full, inp, route)[:, 1].reshape(n, w)
        rows_ = np.arange(n)
        lhs = p1 - p1[rows_, first][:, None] - cumtrapz(r0, self.h, valid)
        _, neg_s = lstsq([np.ones_like(p1), cumtrapz(leak, self.h, valid)], lhs, RIDGE, valid).T
        s = -neg_s
        lo, hi = (1.0 / float(viscosity_ratio(T)) for T in self.t_range)
        temperature = temperature_from_ratio(1.0 / np.clip(s, lo, hi), self.t_range)
        return {"scale": s, "temperature": temperature}


def spool_from_command(buf, first, h: float, tau_v: float, prm, inp) -> np.ndarray:
    """The spool ``x_v`` ``(n, w)`` through the window, the model's lag of its current.

    The plant core (``equations.rhs_batch``) gives the spool's rate
    ``f(x_v, i) = (i - x_v) / tau_v``; with the current ``i`` linear between samples,
    the lag's exact step over ``h`` is::

        x_k = x_{k-1} + tau_v ((g - e) f(x_{k-1}, i_{k-1}) + (1 - g) f(x_{k-1}, i_k)),
        e = exp(-h / tau_v),  g = tau_v (1 - e) / h

    (an explicit step of ``f`` would be far off: ``h / tau_v`` is about 2 at the env's
    sampling).
    Each row starts at its command (the spool at rest) on its first valid sample
    ``first``.  ``buf``: the window's ``(phi, p1, p2, cmd)``, each ``(n, w)``; ``prm``,
    ``inp``: parameter and (constant-command) input rows ``(n w,)`` for the core, one per
    sample.
    """
    from servo_env.model.equations import rhs_batch

    phi, p1, p2, cmd = buf
    n, w = phi.shape
    e = np.exp(-h / tau_v)
    g = tau_v / h * (1 - e)
    rows = np.arange(n) * w
    xv = np.empty_like(cmd)
    xv[:, 0] = cmd[:, 0]
    for k in range(1, w):
        at = np.concatenate([rows + k - 1, rows + k])  # samples k-1, k of every env
        cols = (np.tile(xv[:, k - 1], 2), p1.ravel()[at], p2.ravel()[at], phi.ravel()[at])
        f = rhs_batch(np.zeros(2 * n), np.stack(cols, axis=-1), prm[at], inp[at], np.ones(2 * n))
        xv[:, k] = xv[:, k - 1] + tau_v * ((g - e) * f[:n, 0] + (1 - g) * f[n:, 0])
        restart = first == k
        xv[restart, k] = cmd[restart, k]
    return xv


class RestartingIdentifier(ConditionIdentifier):
    """:class:`ConditionIdentifier` that drops its window after a detected jump.

    After each new interval two tests compare it with the estimate of the window
    before it:

    * **load**: the torque balance over the new interval alone, with the window's
      ``gamma``, ``t_l' = (int (p1 - p2) - gamma int phi - alpha (phi_end - phi_0)) / T``;
      a jump when ``|t_l' - t_l| > tl_threshold``;
    * **input**: the new interval's command leaves the window's envelope
      ``[v_off - v_amp, v_off + v_amp]`` by more than ``cmd_threshold``.

    Both tests run on a full window only.  A jump keeps only the new interval; until the
    window is full again the damping
    (hence ``gamma`` and the oil temperature, which drift slowly) is held at its
    value before the jump and the load is the torque balance's with that ``gamma``.
    ``jumps`` counts the detections per env.
    """

    def __init__(self, *args, tl_threshold: float = 0.03, cmd_threshold: float = 0.03, **kw):
        super().__init__(*args, **kw)
        for name, v in (("tl_threshold", tl_threshold), ("cmd_threshold", cmd_threshold)):
            if not (isinstance(v, int | float) and v > 0):
                raise ValueError(f"{name} must be a number > 0; got {v!r}")
        self.tl_threshold, self.cmd_threshold = float(tl_threshold), float(cmd_threshold)
        self.held = np.full(self.n, np.nan)  # gamma held since a restart, NaN: none
        self.last: dict | None = None
        self.jumps = np.zeros(self.n, dtype=int)

    def reset(self, mask) -> None:
        """Forget the history (and any held damping) where ``mask`` is true."""
        super().reset(mask)
        mask = np.asarray(mask, bool)
        self.held[mask] = np.nan
        if self.last is not None:
            for v in self.last.values():
                v[mask] = np.nan

    def detect(self, prev: dict) -> np.ndarray:
        """Which envs' newest interval disagrees with ``prev``, the window's estimate."""
        m, h = self.m, self.h
        phi, p1, p2, cmd = (b[:, -(m + 1) :] for b in self.buf)
        new_interval = integrated(phi, p1, p2, h, self.alpha)
        tl_new = load_at_damping(new_interval, prev["gamma"], h)
        new = cmd[:, 1:]
        hi = prev["v_off"] + prev["v_amp"] + self.cmd_threshold
        lo = prev["v_off"] - prev["v_amp"] - self.cmd_threshold
        with np.errstate(invalid="ignore"):
            load = np.abs(tl_new - prev["t_l"]) > self.tl_threshold
            inp = (new.max(axis=1) > hi) | (new.min(axis=1) < lo)
        # Only a full window's envelope spans a whole input cycle (4 intervals: 1.7 cycles
        # at w* 0.2), and only its damping is its own: a window refilling after a
        # restart is not tested again until full.
        full = self.count >= self.buf.shape[2]
        return (load | inp) & full & np.isfinite(prev["t_l"])

    def update(self, obs: np.ndarray) -> dict:
        """:meth:`push`, drop the window where :meth:`detect` fires, then estimate."""
        self.push(obs)
        prev = self.last
        if prev is not None:
            jump = self.detect(prev)
            if jump.any():
                self.count[jump] = self.m
                self.held[jump] = prev["gamma"][jump]
                self.jumps += jump
        est = self.estimate()
        self.last = {k: v.copy() for k, v in est.items()}
        return est

    def estimate(self) -> dict:
        """:meth:`ConditionIdentifier.estimate`, with the held damping where one is held."""
        est = super().estimate()
        full = self.count >= self.buf.shape[2]
        self.held[full] = np.nan
        hold = np.isfinite(self.held)
        if hold.any():
            phi, p1, p2, _ = self.buf
            valid = self._valid()
            first = self.buf.shape[2] - self.count
            terms = integrated(phi, p1, p2, self.h, self.alpha, valid, first)
            g = np.where(hold, self.held, est["gamma"])
            tl = load_at_damping(terms, g, self.h)
            lo, hi = (float(viscosity_ratio(T)) for T in self.t_range[::-1])
            temp = temperature_from_ratio(np.clip(g / self.gamma_nom, lo, hi), self.t_range)
            est["gamma"] = g
            est["t_l"] = np.where(hold, np.maximum(tl, 0.0), est["t_l"])
            est["temperature"] = np.where(hold, temp, est["temperature"])
        return est


def identifier_for(
    iface: EnvInterface,
    atlas: Atlas,
    n: int,
    window: int,
    restart: bool = False,
    input_fit: bool = False,
    load_ramp: bool = False,
    **restart_kwargs,
) -> ConditionIdentifier:
    """The identifier of ``n`` envs of interface ``iface``, under ``atlas``'s plant.

    The env's observation layout and ``dt*``, the atlas's plant parameters and oil
    temperature range; a :class:`RestartingIdentifier` (options ``restart_kwargs``) if
    ``restart``, else a :class:`ConditionIdentifier` over ``window`` intervals;
    ``input_fit``: the input from the command's sine fit where it holds; ``load_ramp``:
    the torque balance lets the load ramp over the window.
    """
    cls = RestartingIdentifier if restart else ConditionIdentifier
    return cls(
        n,
        iface.observations,
        iface.dt_star,
        window,
        params=atlas.params(),
        t_range=atlas.bounds["temperature"],
        input_fit=input_fit,
        load_ramp=load_ramp,
        **(restart_kwargs if restart else {}),
    )
