"""``zone-planner``: the clairvoyant planning bound of servo_env/ServoTuning-v1.

A yardstick, not a tuner: it reads the episode's whole condition schedule from the
env (``TuningCore.schedule``: input, load and oil of every coming interval) and the
start's set-points, and plans the set-point path of largest episode reward under
the env's own rules, all read from its interface (``servo_env.envs.interface``):

* the reward is the env's reward object, ``r_k = f(A_k, B_k) - w travel_k`` with
  ``A``, ``B`` the atlas's gain advantage and peak margin at the true condition and
  the applied tuning (:class:`agents.baselines.search.TuningSearch` evaluates the
  atlas's own interpolant); a reward not of that form (linear in the travel) is
  refused;
* the relief valve opens at ``(1 - relief_sag) p_r`` under oscillating flow, so
  the plan is in the dial and scored at the sagged setting; under a plant spread
  (``servo_env.envs.spread``) it reads the episode's valve calibration from the core
  and scores the true openings (it stays a bound);
* the rate limiter's reachable set, ``|dx0| <= r_x0``, ``|dp_r| <= r_p_r`` per step
  (``EnvInterface.step_limits``); the travel ``(|du_x0| + |du_p_r|) / 2``.

The plan is the exact optimum over a set of states per step
(``agents.baselines.planning``, dynamic programming): a product grid -- on an axis
with a rate limit, set-points a quarter of a step's reach apart (:data:`SUBSTEPS`), anchored at the
start's (so that a path can move at the full rate from the first step), plus the
axis's ends; on an axis without one, ``n`` points uniform in the action coordinate
-- and the set-points of three candidate paths, each moved towards its targets
through the rate limiter: the greedy oracle's (``zone-oracle``: the atlas's best
tuning at the condition of the interval just run), its clairvoyant twin (the best
tuning at the coming interval's condition) and the reward's best point on a fine grid
(:meth:`ZonePlanner.peaks`).  The grid's optimum is then refined off the grid
(:meth:`ZonePlanner.refine`: iterative dynamic programming in a tube of lattice
states about the path, the lattice halving, under the same rate limits), which never
lowers its value.  The planner's path is therefore never worse than any candidate
(up to the rounding of the set-points, ``1e-12`` dB a step), and with neither rate
limits nor a travel weight it is the greedy optimum of every step.

Its reward is what its actions earn when the env runs them, so it is an achievable
(non-causal) policy; :func:`plan_episodes` also returns the planned value, which a
run checks against the earned one.  A causal tuner that beats it on an episode
beats a plan over a finer state set than the planner's: the benchmark reports each
such episode as a violation (``bench/bench_bound.py`` looks for them on 200 episodes
of each setting beyond the shipped sets).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.baselines.controllers import _Policy
from agents.baselines.planning import plan_path, plan_states, windows
from agents.baselines.search import TuningSearch
from servo_env.atlas.quantities import zone_quantities
from servo_env.envs.interface import ActionMap, EnvInterface, interface_of, layers

N_FREE = (65, 51)  # grid points of an axis without a rate limit: x0, p_r (action coordinate)
# The bound's grid spacing on a rate-limited axis, limit / SUBSTEPS.  With 2, a causal
# tuner beat the plan on a realistic test episode (by up to 0.86), and the mean bound
# rose from 18.97 to 20.45 with 3 and 20.75 with 4: the grid, not the tuners, set it.
SUBSTEPS = 4
# The third candidate path (ZonePlanner.peaks): the reward's best point on a fine grid
# (x0, p_r points, uniform in the action coordinates) at every PEAK_EVERY-th step.  A
# narrow ridge near x0's upper end, between the 65 x 51 grid's points, let student-mpc
# beat the plan on a steady ideal episode by 0.54 (bench/bench_bound.py, episode 52).
PEAK_GRID = (257, 201)
PEAK_EVERY = 10
# The off-grid refinement of the plan (ZonePlanner.refine): lattice spacings, rounds a
# spacing, the tube's half-width in lattice steps, the gain a round must make, and the
# first spacing per grid spacing.  Without it a causal tuner beat the plan on ideal
# episodes beyond the shipped sets (bench/bench_bound.py); the value still rises a
# little with a wider tube or more levels, which cost time the benchmark's 15 s a set
# does not have.
REFINE_LEVELS = 7
REFINE_ROUNDS = 2
REFINE_REACH = 4
REFINE_GAIN = 1e-9
REFINE_START = 0.5


def travel_weight(reward) -> float:
    """``w`` of a reward ``f(q) - w travel``; ``ValueError`` for any other reward."""
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-12.0, 4.0, (2, 64))
    q = zone_quantities(a, b)
    base = np.asarray(reward(q, np.zeros(64)), float)
    w = float(np.mean(base - np.asarray(reward(q, np.ones(64)), float)))
    for t in (0.25, 2.0):
        got = np.asarray(reward(q, np.full(64, t)), float)
        if not np.allclose(got, base - w * t, rtol=0.0, atol=1e-12):
            raise ValueError(
                f"zone-planner needs a reward of the form f(A, B) - w * travel; "
                f"{getattr(reward, 'name', type(reward).__name__)!r} is not linear in the travel"
            )
    return w


def axis_grid(
    lo: float,
    hi: float,
    start: float,
    limit: float | None,
    free: np.ndarray,
    substeps: int = SUBSTEPS,
):
    """An axis's grid of set-points (module docstring): sorted, within ``[lo, hi]``.

    Spaced ``limit / substeps`` on a rate-limited axis (``zone-mpc``'s plans take 2).
    """
    if limit is None or not np.isfinite(limit):
        return free
    h = min(limit / substeps, (hi - lo) / (len(free) - 1))
    pts = start + h * np.arange(np.floor((lo - start) / h), np.floor((hi - start) / h) + 1)
    pts = np.concatenate([[lo], pts[(pts > lo + 1e-12 * h) & (pts < hi - 1e-12 * h)], [hi]])
    return pts


def greedy_path(
    actions: ActionMap, targets: np.ndarray, start: np.ndarray, limits, calibration=None
) -> tuple[np.ndarray, np.ndarray]:
    """Set-points ``(H, 2)`` and coordinates ``(H, 2)`` of steering at ``targets`` ``(H, 2)``.

    ``targets`` are effective ``(x0, p_r)`` (the true openings, under a plant spread of
    ``calibration`` ``(2,)``); each step's action is the one the oracle sends
    (``ActionMap.action``, float32) and the set-points are what the env's rate limiter
    makes of it (``ActionMap.reach``).
    """
    acts = actions.action(targets[:, 0], targets[:, 1], calibration=calibration).astype(np.float64)
    h = len(acts)
    sp, u = np.empty((h, 2)), np.empty((h, 2))
    x0, pr = start[0:1], start[1:2]
    for k in range(h):
        x0, pr, uk = actions.reach(np.clip(acts[k : k + 1], -1.0, 1.0), x0, pr, limits)
        sp[k] = x0[0], pr[0]
        u[k] = uk[0]
    return sp, u


@dataclass
class Plan:
    """One episode's plan: set-points ``(H, 2)`` (x0, dial ``p_r``), their actions, value."""

    setpoints: np.ndarray
    actions: np.ndarray
    value: float


class ZonePlanner:
    """Plans episodes of an env (module docstring) from its schedule and start."""

    def __init__(self, interface: EnvInterface, search: TuningSearch | None = None):
        self.iface = interface
        self.map = interface.actions
        self.search = search if search is not None else TuningSearch(interface.atlas)
        self.reward = interface.reward
        self.c = 0.5 * travel_weight(self.reward)
        self.limits = interface.step_limits
        cfg = interface.config
        self.free = [
            self.map.x0(np.linspace(-1.0, 1.0, N_FREE[0])),
            self.map.p_r(np.linspace(-1.0, 1.0, N_FREE[1])),
        ]
        self.ranges = [cfg.x0_range, cfg.p_r_range]

    def _rewards(self, q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
        return np.asarray(self.reward(zone_quantities(q_a, q_b), np.zeros(q_a.shape)), float)

    def problem(self, schedule: np.ndarray, start_setpoints, start_u, calibration=None) -> Problem:
        """The planning problem of one episode of ``H`` steps (:class:`Problem`).

        ``schedule`` ``(H + 1, 4)``: the condition of the interval before the first step
        (the warm-up), then of each step (one env's ``TuningCore.schedule``);
        ``start_setpoints`` ``(x0, p_r)`` and ``start_u`` the action coordinates the
        episode starts from (after the reset); ``calibration`` the episode's valve
        factors ``(1 + d_x0, 1 + d_p_r)`` under a plant spread (``envs.spread``; the
        atlas's clip onto its grid is the valves' travel), ``None`` without.
        """
        lim = self.limits
        start = np.asarray(start_setpoints, float)
        s_all = self.search.slices(*np.asarray(schedule, float).T)
        sl = s_all[1:]  # the steps' own
        kx, kp = (1.0, 1.0) if calibration is None else (float(c) for c in calibration)
        # a dial (x0, p_r) opens the valves at (x0 kx, p_r sag kp): 1.0 leaves the bits
        sag = self.map.sag_factor(np.asarray(schedule)[1:, 1]) * kp
        # candidates: the greedy oracle (one interval late, as zone-oracle acts) and its
        # clairvoyant twin
        cands = []
        for s in (s_all[:-1], sl):
            x0, pr, _ = self.search.best(s)
            cands.append(greedy_path(self.map, np.stack([x0, pr], 1), start, lim, calibration))
        cands.append(greedy_path(self.map, self.peaks(sl, sag, kx), start, lim, calibration))
        sx = np.stack([c[0][:, 0] for c in cands], 1)
        sp = np.stack([c[0][:, 1] for c in cands], 1)
        sux = np.stack([c[1][:, 0] for c in cands], 1)
        sup = np.stack([c[1][:, 1] for c in cands], 1)
        ab = np.stack(
            [self.search.at(sl, sx[:, j] * kx, sp[:, j] * sag) for j in range(len(cands))], 1
        )
        gx = axis_grid(*self.ranges[0], start[0], None if lim is None else lim[0], self.free[0])
        gp = axis_grid(*self.ranges[1], start[1], None if lim is None else lim[1], self.free[1])
        ux, up = self.map.coordinates(gx, gp)
        vals = np.empty((len(sl), 2, len(gx), len(gp)))
        for f in np.unique(sag):
            m = sag == f
            vals[m] = self.search.on_grid(sl[m], gx * kx, gp * f)
        return Problem(
            self._rewards(vals[:, 0], vals[:, 1]),
            gx,
            gp,
            ux,
            up,
            self._rewards(ab[..., 0], ab[..., 1]),
            sx,
            sp,
            sux,
            sup,
            np.array([start[0], start[1], start_u[0], start_u[1]], float),
            (np.inf, np.inf) if lim is None else (float(lim[0]), float(lim[1])),
            self.c,
            sl,
            sag,
            kx,
        )

    def peaks(self, sl: np.ndarray, sag: np.ndarray, kx: float = 1.0) -> np.ndarray:
        """The third candidate's targets ``(H, 2)``: effective ``(x0, p_r)`` (module docstring).

        The reward's best point on a fine grid (:data:`PEAK_GRID`, uniform in the action
        coordinates) at every :data:`PEAK_EVERY`-th step's condition, each step
        steering at its nearest sampled step's: a narrow ridge of the reward that
        the planner's grid and the margin's search step over is found there.  ``sag``
        and ``kx`` the valves' factors on the dials (:meth:`problem`).
        """
        h = len(sl)
        idx = np.arange(0, h, PEAK_EVERY)
        gx = self.map.x0(np.linspace(-1.0, 1.0, PEAK_GRID[0]))
        gp = self.map.p_r(np.linspace(-1.0, 1.0, PEAK_GRID[1]))
        f = sag[idx]
        best = np.empty((len(idx), 2))
        for v in np.unique(f):
            m = f == v
            ab = self.search.on_grid(sl[idx[m]], gx * kx, gp * v)
            k = np.argmax(self._rewards(ab[:, 0], ab[:, 1]).reshape(int(m.sum()), -1), axis=1)
            best[m] = np.stack([gx[k // len(gp)] * kx, gp[k % len(gp)] * v], 1)
        near = np.minimum(np.round(np.arange(h) / PEAK_EVERY).astype(int), len(idx) - 1)
        return best[near]

    def plan(self, schedule: np.ndarray, start_setpoints, start_u, calibration=None) -> Plan:
        """The best path of one episode (arguments of :meth:`problem`), refined.

        The grid's optimum (:meth:`Problem.solve`), then :meth:`refine`.
        """
        prob = self.problem(schedule, start_setpoints, start_u, calibration)
        return self.refine(prob, prob.solve(self.map))

    def refine(self, prob: Problem, plan: Plan) -> Plan:
        """``plan`` refined off the grid: iterative dynamic programming in a tube.

        Each round solves the problem again (``planning.plan_states``, exact) over the
        states of a tube about the path: per step, the path's own set-points, the
        candidate paths' (``prob.sx``, ``prob.sp``) and a lattice in action
        coordinates, ``delta (round(u_k / delta) + j)`` for ``|j| <= REFINE_REACH`` on
        each axis (clipped to the box; a lattice shared by the steps, so that a path
        can hold a set-point off the grid).  ``delta`` starts at half the grid's
        median spacing and halves, :data:`REFINE_LEVELS` times, after a round that
        gains nothing (at most :data:`REFINE_ROUNDS` rounds a spacing).  The path is
        a state of every round, so the value never falls; the rate limits are the
        same.
        """
        sl, sag, kx = prob.slices, prob.sag, prob.kx
        rx, rp = prob.limits
        delta = REFINE_START * np.array([np.median(np.diff(prob.ux)), np.median(np.diff(prob.up))])
        offs = np.arange(-REFINE_REACH, REFINE_REACH + 1)
        cur, value = plan.setpoints, plan.value
        for _ in range(REFINE_LEVELS):
            for _ in range(REFINE_ROUNDS):
                u = np.stack(self.map.coordinates(cur[:, 0], cur[:, 1]), 1)
                lat = [
                    np.clip(d * (np.round(u[:, j : j + 1] / d) + offs), -1.0, 1.0)
                    for j, d in enumerate(delta)
                ]
                lux = np.repeat(lat[0], len(offs), axis=1)
                lup = np.tile(lat[1], (1, len(offs)))
                x = np.concatenate([cur[:, :1], prob.sx, self.map.x0(lux)], 1)
                p = np.concatenate([cur[:, 1:], prob.sp, self.map.p_r(lup)], 1)
                ux, up = self.map.coordinates(x, p)
                ab = self.search.at_each(sl, x * kx, p * sag[:, None])
                w = self._rewards(ab[:, 0], ab[:, 1])
                codes, got = plan_states(w, x, p, ux, up, prob.start, rx, rp, float(prob.c))
                if not got > value + REFINE_GAIN:
                    break
                k = np.arange(len(codes))
                cur, value = np.stack([x[k, codes], p[k, codes]], 1), float(got)
            delta = 0.5 * delta
        ua, ub = self.map.coordinates(cur[:, 0], cur[:, 1])
        return Plan(cur, np.clip(np.stack([ua, ub], 1), -1.0, 1.0), value)


@dataclass
class Problem:
    """One episode's planning problem, in the terms of ``planning.plan_path``.

    ``wg`` ``(H, nx, np)``: each step's reward at zero travel on the grid ``gx x gp``
    (set-points; ``ux``, ``up`` their action coordinates); ``ws``, ``sx``, ``sp``,
    ``sux``, ``sup`` ``(H, S)``: the same of the candidate paths' set-points;
    ``start`` ``(x0, p_r, u_x0, u_p_r)``; ``limits`` per step (``inf``: none); ``c``
    half the reward's travel weight; ``slices`` and ``sag`` each step's tuning spline
    (``TuningSearch.slices``) and relief factor (its sag, times its calibration under a
    plant spread), ``kx`` the metering orifice's calibration factor, for
    :meth:`ZonePlanner.refine`.
    """

    wg: np.ndarray
    gx: np.ndarray
    gp: np.ndarray
    ux: np.ndarray
    up: np.ndarray
    ws: np.ndarray
    sx: np.ndarray
    sp: np.ndarray
    sux: np.ndarray
    sup: np.ndarray
    start: np.ndarray
    limits: tuple[float, float]
    c: float
    slices: np.ndarray
    sag: np.ndarray
    kx: float = 1.0

    def solve(self, actions: ActionMap) -> Plan:
        """The optimal path, its actions (float64, in the box) and its planned value."""
        rx, rp = self.limits
        lox, hix = windows(self.gx, rx)
        lop, hip = windows(self.gp, rp)
        codes, value = plan_path(
            self.wg, self.gx, self.gp, self.ux, self.up,
            self.ws, self.sx, self.sp, self.sux, self.sup,
            self.start, rx, rp, float(self.c), lox, hix, lop, hip,
        )  # fmt: skip
        npr = len(self.gp)
        ng = len(self.gx) * npr
        on_grid = codes < ng
        k = np.arange(len(codes))
        spec = np.where(on_grid, 0, codes - ng)
        flat = np.minimum(codes, ng - 1)
        x = np.where(on_grid, self.gx[flat // npr], self.sx[k, spec])
        p = np.where(on_grid, self.gp[flat % npr], self.sp[k, spec])
        ua, ub = actions.coordinates(x, p)
        acts = np.clip(np.stack([ua, ub], 1), -1.0, 1.0)
        return Plan(np.stack([x, p], 1), acts, float(value))


def find_core(env):
    """The batched core beneath a ServoTuning vector env, wrapped or not (its schedule)."""
    for obj in layers(env):
        core = getattr(obj, "core", None)
        if core is not None and hasattr(core, "schedule"):
            return core
    raise ValueError(
        f"zone-planner reads the env's schedule: env must be a ServoTuning vector env, "
        f"wrapped or not; got {type(env).__name__}"
    )


class ZonePlannerController(_Policy):
    """``zone-planner`` as a policy of a vector env (module docstring).

    At each episode's start (``episode_start``) it plans that episode over
    ``horizon`` steps (default the env's ``max_episode_steps``, else its config's
    ``horizon``); each step it sends the plan's action for the step the env is at.
    ``plans[b]`` is env ``b``'s current :class:`Plan`.
    """

    oracle = True  # privileged: evaluate.py reports no identification error for it

    def __init__(self, env, horizon: int | None = None):
        self.iface = interface_of(env)
        self.core = find_core(env)
        self.planner = ZonePlanner(self.iface)
        self.horizon = horizon or self.core.max_steps or self.iface.config.horizon
        self.plans: list[Plan] = []
        self.last_estimate = None

    def _act(self, obs, episode_start):
        core = self.core
        if len(obs) != core.n:
            raise ValueError(f"obs holds {len(obs)} environments, the env {core.n}")
        fresh = [b for b in range(core.n) if episode_start[b] or not self.plans]
        if fresh:
            if not self.plans:
                self.plans = [Plan(np.zeros((0, 2)), np.zeros((0, 2)), 0.0)] * core.n
            sched = core.schedule(self.horizon)
            for b in fresh:
                if core.k[b] != 0:
                    raise RuntimeError(
                        f"zone-planner: env {b} is at step {core.k[b]}, not at an episode's start"
                    )
                calib = None if core.spread is None else core.calibration[b]
                self.plans[b] = self.planner.plan(
                    sched[b], (core.x0[b], core.pr[b]), core.u[b], calib
                )
        out = np.empty((core.n, 2))
        for b, plan in enumerate(self.plans):
            out[b] = plan.actions[min(int(core.k[b]), len(plan.actions) - 1)]
        return out
