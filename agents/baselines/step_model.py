"""``step-model``: ``step-oracle``'s search, causal: from the identified state, on the model.

``step-oracle`` (``agents.baselines.tracking``) simulates every tuning of the grid over
the coming interval from the env's true state, reference, load and oil, and applies the
best.  ``step-model`` asks the same question of what a rig's computer has:

* **the state** at the interval's end: the last samples of the speed and both pressures
  as sensed, and the spool from the command through the model's lag
  (``identification.spool_from_command``, the loop's current inside the plant's own
  right-hand side);
* **the condition**: the load ``t_l`` and the oil temperature from the torque balance
  over the last ``window`` intervals (``identification.ConditionIdentifier``);
* **the reference** over the coming interval: where the window's reference holds a sine
  (``input_fit.SineFit``: ``a + b s + (C + E s) sin(w tau) + (D + F s) cos(w tau)``,
  ``tau`` from the newest sample, ``s = tau / span``), that sine extrapolated, as the
  plant core's input ``v_off + off_rate t + (v_amp + amp_rate t) sin(w t + phase)``
  with ``v_off = a``, ``off_rate = b / span``, ``v_amp = hypot(C, D)``,
  ``amp_rate = (C E + D F) / (v_amp span)``, ``phase = atan2(D, C)``; where it holds a
  square wave instead (:func:`square_fit`: two edges or more, evenly spaced), that wave
  extrapolated, its next edge included; elsewhere (a step) the last reference held;
* **the model**: the nominal plant (``PlantParams`` at the identified oil, the env's
  loop ``eps``, sag factor and model options), integrated by the env's own
  ``integrator.simulate``.

Each candidate ``u`` of :data:`tracking.GRID` is scored by the env's tracking reward of
the simulated interval, ``r(v_ref - phi_sim) - w travel(u, u_now)``, and the best is
sent.  It knows nothing of the plant spread (``servo_env.envs.spread``): the valves are
its dials.
"""

from __future__ import annotations

import numpy as np

from agents.baselines.identification import ConditionIdentifier, spool_from_command
from agents.baselines.input_fit import SineFit
from agents.baselines.tracking import GRID
from servo_env.model.integrator import PlantState, simulate
from servo_env.model.oil import params_at_temperature
from servo_env.model.packing import P_PR, P_X0, PHI, pack_params
from servo_env.model.params import PlantParams
from servo_env.model.signals import KINDS, command_batch, pack_input

T_RANGE = (30.0, 60.0)  # the scenarios' oil: the identifier's temperature range
T_L_MAX = 0.232  # the scenarios' largest load: a first window's fit can overshoot it


class StepModel:
    """The step-ahead search from the identified state on the nominal model (module doc)."""

    def __init__(self, grid=GRID, window: int = 4):
        self.grid = np.asarray(grid, float)
        self.window = int(window)
        self.params = PlantParams()
        self._ident: ConditionIdentifier | None = None
        self._w_hint = np.zeros(0)  # the frequency each env's last sine fit found

    def reset(self, n: int) -> None:
        """``n`` episodes start: forget every window."""
        self._ident = None
        self.n = int(n)

    def _forecast(self, cmd_now: np.ndarray) -> np.ndarray:
        """The plant core's input rows ``(n, N_INPUT)`` of the coming interval, from ``t = 0``."""
        ident = self._ident
        if ident is None:
            raise RuntimeError("step-model forecasts from its window: call it first")
        fit = self._sine.fit(ident.buf[3], ident._valid(), self._w_hint)
        self._w_hint = np.where(fit["ok"], fit["w"], self._w_hint)
        ok = fit["ok"]
        a, b, c, d, e, f = np.where(ok[:, None], fit["coef"], 0.0).T
        amp = np.hypot(c, d)
        span = fit["span"]
        sq = square_fit(ident.buf[3], ident._valid(), self._sine.h)
        square = sq["ok"] & ~ok
        v_off = np.where(ok, a, cmd_now[:, -1])
        kind = np.where(ok, KINDS["sine"], KINDS["const"]).astype(float)
        w, phase = np.where(ok, fit["w"], 1.0), np.arctan2(d, c)
        if square.any():
            kind[square] = KINDS["square"]
            v_off[square], amp[square] = sq["v_off"][square], sq["v_amp"][square]
            w[square], phase[square] = sq["w"][square], sq["phase"][square]
        return pack_input(
            len(ok),
            kind=kind,
            v_off=v_off,
            v_amp=amp,
            w=w,
            phase=phase,
            off_rate=b / span,
            amp_rate=np.where(amp > 0, (c * e + d * f) / np.maximum(amp, 1e-12) / span, 0.0),
        )

    def __call__(self, interface, obs: np.ndarray, info: dict) -> np.ndarray:
        """Each environment's action: the candidate of best simulated reward."""
        obs = np.asarray(obs, float)
        n, cfg = len(obs), interface.config
        layout, acts = interface.observations, interface.actions
        m, h = layout.n_samples, interface.dt_star / layout.n_samples
        if self._ident is None or self._ident.n != n:
            self._ident = ConditionIdentifier(
                n, layout, interface.dt_star, self.window, self.params, T_RANGE
            )
            self._ident.reset(np.ones(n, bool))
            self._sine = SineFit(h, m)
            self._w_hint = np.full(n, np.nan)
            self._times = np.arange(1, m + 1) * h  # the coming interval's samples, t* from 0
        est = self._ident.update(obs)
        sig = layout.decode(obs)
        t_l = np.clip(est["t_l"], 0.0, T_L_MAX)
        pp = params_at_temperature(est["temperature"], self.params.replace(t_l=t_l))
        u_now = np.asarray(sig["u"], float)
        x_now, p_now = acts.x0(u_now[:, 0]), acts.p_r(u_now[:, 1])
        env_rows = pack_params(
            n,
            pp,
            config="new",
            x0=x_now,
            p_r=p_now,
            eps=cfg.eps,
            cavitation=bool(cfg.cavitation),
        )
        # the spool at the interval's end, through the model's lag of the loop's current
        prm_w = np.repeat(env_rows, m, axis=0)  # row b m + j: env b's sample j
        cmd = np.asarray(sig["cmd"], float)
        inp_w = pack_input(n * m, kind="const", v_off=cmd.reshape(-1), v_amp=0.0)
        buf = tuple(np.asarray(sig[k], float) for k in ("phi", "p1", "p2", "cmd"))
        xv = spool_from_command(buf, np.zeros(n, int), h, float(pp.tau_v), prm_w, inp_w)
        y0 = np.stack([xv[:, -1], sig["p1"][:, -1], sig["p2"][:, -1], sig["phi"][:, -1]], 1)
        # every candidate for every env in one batch: row c * n + b
        cands = np.asarray(acts.action(*self.grid.T, effective=False), float)  # (C, 2)
        k = len(cands)
        u_c = np.repeat(cands, n, axis=0)
        x_c, p_c = acts.x0(u_c[:, 0]), acts.p_r(u_c[:, 1])
        sag = acts.sag_factor(np.tile(est["v_amp"], k))
        prm = np.tile(env_rows, (k, 1))  # row c n + b: candidate c on env b
        prm[:, P_X0], prm[:, P_PR] = x_c, p_c * sag
        inp = np.tile(self._forecast(cmd), (k, 1))
        st = PlantState(np.tile(y0, (k, 1)))  # the route from the spool, no step size hint
        samples = simulate(st, prm, inp, interface.dt_star, m, rtol=cfg.rtol, atol=cfg.atol)
        ref = command_batch(np.broadcast_to(self._times, (n * k, m)).copy(), inp)
        err = ref - samples[:, :, PHI]
        travel = acts.travel(u_c, np.tile(u_now, (k, 1)))
        score = np.asarray(interface.reward(err, travel), float).reshape(k, n)
        return cands[score.argmax(axis=0)].astype(np.float32)


def square_fit(y: np.ndarray, valid: np.ndarray, h: float) -> dict:
    """A square wave in windows ``y`` ``(n, L)`` (newest sample last), from its edges.

    An edge is a step between two valid samples of more than half the window's range;
    with two edges or more whose spacings agree within :data:`EDGE_AGREE`, the wave is
    ``v_off + v_amp sign(sin(w t + phase))``, ``t`` from the newest sample: ``v_off``,
    ``v_amp`` the window's mid-range and half-range, ``w = pi / half`` (``half`` the
    median spacing), and ``phase`` putting the last edge (midway between its samples)
    at ``sin = 0``, rising to the level the newest sample holds.  Arrays ``(n,)`` and
    ``ok``.
    """
    n, length = y.shape
    out = {k: np.full(n, np.nan) for k in ("v_off", "v_amp", "w", "phase")}
    out["ok"] = np.zeros(n, bool)
    for i in range(n):
        v = np.flatnonzero(valid[i])
        if len(v) < 3:
            continue
        yi = y[i, v]
        hi, lo = yi.max(), yi.min()
        if hi - lo < EDGE_MIN:
            continue
        jumps = np.flatnonzero(np.abs(np.diff(yi)) > 0.5 * (hi - lo))
        if len(jumps) < 2:
            continue
        times = (0.5 * (v[jumps] + v[jumps + 1]) - (length - 1)) * h  # t* from the newest
        gaps = np.diff(times)
        half = float(np.median(gaps))
        if half <= 0 or np.abs(gaps - half).max() > EDGE_AGREE * half:
            continue
        w = np.pi / half
        high = yi[-1] >= 0.5 * (hi + lo)
        out["v_off"][i], out["v_amp"][i], out["w"][i] = 0.5 * (hi + lo), 0.5 * (hi - lo), w
        out["phase"][i] = (0.0 if high else np.pi) - w * times[-1]
        out["ok"][i] = True
    return out


EDGE_MIN = 0.01  # a window's range below which there is no square wave to see
EDGE_AGREE = 0.1  # edge spacings within 10 % of their median: one square wave
