"""``zone-mpc``: receding-horizon planning of the set-point path, a causal tuner.

The greedy tuners (``zone-oracle``, ``zone-adaptive``) send the atlas's best tuning
at the condition and let the env's rate limiter take the set-points there, one axis
at a time, through whatever the path crosses; where the reward is clipped flat far
outside the zone, a tuner that only looks one step ahead does not move at all.  A
receding-horizon controller instead plans the next ``horizon`` steps each step,
under the env's own rules (the reward object, the relief sag and the rate
limiter's reachable box: the same problem as :mod:`agents.baselines.planner`'s), and
sends the first step's action.

What it cannot know is the future condition: it forecasts *persistence*, the
condition it has now holding for the whole horizon,

    max_{s_1..s_H}  sum_k  W(s_k; c_now) - c (|du_x|_k + |du_p|_k)

from the set-points applied now, over a product grid anchored at them (spaced half
a step's reach on a rate-limited axis, 65 x 51 uniform on a free one:
``planner.axis_grid``) plus the greedy path towards the best tuning at ``c_now``.
The condition ``c_now`` is the one a tuner has:

* ``zone-mpc``: identified from the observations by
  :class:`agents.baselines.identification.RestartingIdentifier`, the input from the
  command's sine fit and the load let ramp over the window (``input_fit=True``,
  ``load_ramp=True``: ``zone-adaptive-cd``'s identification);
* ``zone-oracle-mpc`` (``oracle=True``): the true condition of the interval just
  run, read from the env's info as ``zone-oracle`` reads it.  Privileged like the
  greedy oracle but rate-aware: the yardstick a rate-limited setting needs, and
  still causal, so the clairvoyant ``zone-planner`` bounds it.

With neither rate limits nor travel weight the plan's first step is the best
grid-or-greedy state at ``c_now``: the greedy oracle's choice, or better.
"""

from __future__ import annotations

import numpy as np

from agents.baselines.controllers import _Policy
from agents.baselines.identification import ConditionIdentifier, identifier_for
from agents.baselines.planner import ZonePlanner, axis_grid, find_core
from agents.baselines.planning import plan_path, windows
from agents.baselines.valves import ValveIdentifier
from servo_env.envs.interface import (
    INFO_CONDITION,
    info_calibrations,
    info_conditions,
    interface_of,
)

DEFAULT_HORIZON = 8  # steps: 0.8 s of rig time at the default interval (docs: "zone-mpc")
MPC_SUBSTEPS = 2  # grid spacing of the plans on a rate-limited axis: half a step's reach


class RecedingPlanner:
    """First actions of persistence-forecast plans (module docstring), batched over envs."""

    def __init__(self, planner: ZonePlanner, horizon: int = DEFAULT_HORIZON):
        if not (isinstance(horizon, (int, np.integer)) and horizon >= 1):
            raise ValueError(f"horizon must be an integer >= 1; got {horizon!r}")
        self.planner = planner
        self.horizon = int(horizon)

    def actions(
        self,
        cond: np.ndarray,
        setpoints: np.ndarray,
        u: np.ndarray,
        calibration: np.ndarray | None = None,
    ) -> np.ndarray:
        """The plans' first actions ``(n, 2)`` (float64, in the box).

        ``cond`` ``(n, 4)``: ``(v_off, v_amp, t_l, temperature)`` forecast to persist;
        ``setpoints`` ``(n, 2)`` the applied ``(x0, dial p_r)``; ``u`` ``(n, 2)`` their
        action coordinates; ``calibration`` ``(n, 2)`` the valves' factors of a plant
        spread, known to an oracle (``None``: the valves are their dials).  A grid state
        farther than ``horizon`` steps' reach is left out: no path of the horizon gets
        there, so the plan is the same.
        """
        pl, h = self.planner, self.horizon
        cond = np.asarray(cond, float)
        if cond.ndim != 2 or cond.shape[1] != 4:
            raise ValueError(f"cond must have shape (n, 4); got {cond.shape}")
        n = len(cond)
        s = pl.search.slices(*cond.T)
        bx, bp, _ = pl.search.best(s)
        sag = pl.map.sag_factor(cond[:, 1])
        kx = np.ones(n)
        if calibration is not None:  # a dial opens the valves at (x0 kx, p_r sag kp)
            factors = np.asarray(calibration, float)
            kx, sag = factors[:, 0], sag * factors[:, 1]
        lim = pl.limits
        rx, rp = (np.inf, np.inf) if lim is None else (float(lim[0]), float(lim[1]))
        # the greedy paths, all envs at once (planner.greedy_path's arithmetic)
        acts = np.clip(pl.map.action(bx, bp, calibration=calibration).astype(np.float64), -1.0, 1.0)
        sp, su = np.empty((n, h, 2)), np.empty((n, h, 2))
        x0, pr = setpoints[:, 0].astype(float), setpoints[:, 1].astype(float)
        for k in range(h):
            x0, pr, uk = pl.map.reach(acts, x0, pr, lim)
            sp[:, k, 0], sp[:, k, 1], su[:, k] = x0, pr, uk
        ab = pl.search.at(
            np.repeat(s, h, axis=0),
            (sp[..., 0] * kx[:, None]).ravel(),
            (sp[..., 1] * sag[:, None]).ravel(),
        ).reshape(n, h, 2)
        ws = pl._rewards(ab[..., 0], ab[..., 1])
        grids = []
        for b in range(n):
            axes = []
            for j, r in enumerate((rx, rp)):
                g = axis_grid(*pl.ranges[j], setpoints[b, j], r, pl.free[j], MPC_SUBSTEPS)
                if np.isfinite(r):
                    reach = h * r * (1 + 1e-9)
                    g = g[np.abs(g - setpoints[b, j]) <= reach]
                axes.append(g)
            grids.append(axes)
        vals = pl.search.on_grids(
            s,
            [g[0] * f for g, f in zip(grids, kx, strict=True)],
            [g[1] * f for g, f in zip(grids, sag, strict=True)],
        )
        out = np.empty((n, 2))
        for b in range(n):
            gx, gp = grids[b]
            ux, up = pl.map.coordinates(gx, gp)
            w = np.ascontiguousarray(
                np.broadcast_to(pl._rewards(vals[b][0], vals[b][1]), (h, len(gx), len(gp)))
            )
            lox, hix = windows(gx, rx)
            lop, hip = windows(gp, rp)
            codes, _ = plan_path(
                w, gx, gp, ux, up,
                ws[b][:, None], sp[b, :, :1], sp[b, :, 1:], su[b, :, :1], su[b, :, 1:],
                np.array([setpoints[b, 0], setpoints[b, 1], u[b, 0], u[b, 1]], float),
                rx, rp, float(pl.c), lox, hix, lop, hip,
            )  # fmt: skip
            c0 = int(codes[0])
            if c0 < len(gx) * len(gp):
                x, p = gx[c0 // len(gp)], gp[c0 % len(gp)]
            else:
                x, p = sp[b, 0]
            out[b] = np.clip(np.stack(pl.map.coordinates(x, p)), -1.0, 1.0)
        return out


class ZoneMPCController(_Policy):
    """``zone-mpc`` (identified condition) or ``zone-oracle-mpc`` (``oracle=True``).

    Module docstring.  ``horizon`` steps planned each step; ``window`` of the
    identifier in control intervals; ``input_fit``: its input from the command's sine
    fit (``agents.baselines.input_fit``); ``load_ramp``: its torque balance lets the
    load ramp over the window; ``valves`` (``zone-mpc-valves``): the valves' calibration
    identified too (``agents.baselines.valves``), and the plans scored at the openings it
    implies, for a plant that is not its model; ``valves="known"``: the plant's own
    factors instead, read from ``info["plant"]`` (privileged: what a perfect
    identification of the valves would earn, ``bench/bench_valve_knowledge.py``).
    ``last_estimate`` holds the condition the last plan assumed (and, with ``valves``,
    the factors ``k_x``, ``k_p``).
    """

    def __init__(
        self,
        env,
        *,
        horizon: int = DEFAULT_HORIZON,
        oracle: bool = False,
        window: int = 4,
        input_fit: bool = False,
        load_ramp: bool = False,
        valves: bool | str = False,
    ):
        if valves not in (False, True, "known") or (valves and oracle):
            raise ValueError(
                f"valves must be True, False or 'known', and False with oracle=True; got {valves!r}"
            )
        self.iface = interface_of(env)
        self.core = find_core(env)
        self.receding = RecedingPlanner(ZonePlanner(self.iface), horizon)
        self.oracle = oracle
        self.window = window
        self.input_fit = input_fit
        self.load_ramp = load_ramp
        self._ident: ConditionIdentifier | None = None
        self._cond: np.ndarray | None = None
        self._calibration: np.ndarray | None = None
        self.valves = valves
        self._valves: ValveIdentifier | None = None
        self.last_estimate: dict | None = None

    def observe_infos(self, infos) -> None:
        """The true condition of the interval just run (used only when ``oracle``).

        Under a plant spread, the valves' calibration too (``info["plant"]``).
        """
        if self.oracle or self.valves == "known":
            self._calibration = info_calibrations(infos)
        if self.oracle:
            self._cond = info_conditions(infos)

    def oracle_actions(self, infos) -> np.ndarray:
        """``oracle=True``: the plans' first actions ``(n, 2)`` at the conditions in ``infos``."""
        if not self.oracle:
            raise RuntimeError("oracle_actions needs oracle=True")
        self.observe_infos(infos)
        return self._act(np.zeros((len(infos), 0)), np.zeros(len(infos), dtype=bool))

    def _condition(self, obs, episode_start) -> np.ndarray:
        n = len(obs)
        if self.oracle:
            if self._cond is None or len(self._cond) != n:
                raise RuntimeError(
                    "oracle=True needs observe_infos(infos) (the reset infos first) before predict"
                )
            return self._cond
        if self._ident is None or self._ident.n != n:
            self._ident = identifier_for(
                self.iface,
                self.iface.atlas,
                n,
                self.window,
                restart=True,
                input_fit=self.input_fit,
                load_ramp=self.load_ramp,
            )
            episode_start = np.ones(n, dtype=bool)
        self._ident.reset(episode_start)
        est = self._ident.update(obs)
        return np.stack([np.asarray(est[k], float) for k in INFO_CONDITION], axis=1)

    def _act(self, obs, episode_start):
        core = self.core
        if len(obs) != core.n:
            raise ValueError(f"obs holds {len(obs)} environments, the env {core.n}")
        cond = self._condition(obs, episode_start)
        self.last_estimate = {k: cond[:, j] for j, k in enumerate(INFO_CONDITION)}
        calib = self._calibration if self.oracle else None
        if self.valves == "known":
            if self._calibration is None or len(self._calibration) != len(obs):
                raise RuntimeError(
                    "valves='known' needs observe_infos(infos) (the reset infos first) "
                    "before predict, on a plant spread"
                )
            calib = self._calibration
            self.last_estimate.update(k_x=calib[:, 0].copy(), k_p=calib[:, 1].copy())
        elif self.valves:
            calib = self._identified_valves(obs, episode_start, cond)
            self.last_estimate.update(k_x=calib[:, 0].copy(), k_p=calib[:, 1].copy())
        return self.tuning_at(cond, calib)

    def _identified_valves(self, obs, episode_start, cond) -> np.ndarray:
        n = len(obs)
        if self._valves is None or self._valves.n != n:
            iface = self.iface
            self._valves = ValveIdentifier(
                n, iface.observations, iface.actions, iface.dt_star, iface.atlas.params()
            )
            episode_start = np.ones(n, dtype=bool)
        self._valves.reset(episode_start)
        return self._valves.update(obs, cond[:, 3], cond[:, 1]).copy()

    def tuning_at(self, cond: np.ndarray, calibration: np.ndarray | None = None) -> np.ndarray:
        """The plans' first actions ``(n, 2)`` at conditions ``cond`` ``(n, 4)``, from now.

        ``(v_off, v_amp, t_l, temperature)`` per env, forecast to persist, and the valves'
        factors ``calibration`` ``(n, 2)`` (``None``: the valves are their dials); the
        plans start from the set-points the env has applied.
        """
        core = self.core
        return self.receding.actions(cond, np.stack([core.x0, core.pr], 1), core.u, calibration)
