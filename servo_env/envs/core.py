"""The batched cores of servo_env's envs: ``n`` environments held in numpy arrays.

:class:`EnvCore` is the one implementation behind the single env and both vector
envs of every task (``envs/single.py`` states the design choices); what scores a
step is the task's, in a subclass: ``tuning_core.TuningCore`` (ServoTuning-v1, the
zone atlas) and ``tracking.core.TrackingCore`` (ServoTracking-v0).  Every call is
**compute, then commit**: :meth:`EnvCore.prepare_step` and
:meth:`EnvCore.prepare_reset` validate their arguments and compute the new
rows of every array (plant state, tunings, tables, generators) into a
:class:`Pending` without touching the core; :meth:`EnvCore.commit` then applies
one or several of them with plain assignments, after :meth:`EnvCore.observe`
has taken each one's sensor readings (the only draws from the environments' own
generators, and nothing after them can fail).  A refused call or a failure in
the middle (``integrator.IntegrationError``, a reward function or scenario generator
that raises) therefore leaves the core exactly as it was, generators included,
and a vector env can step some environments and reset others as one
all-or-nothing call.
"""

from __future__ import annotations

import warnings
from typing import cast

import numpy as np
from gymnasium import spaces

from servo_env.common.checks import ResetNeededError, check_actions
from servo_env.common.checks import check_int as _int
from servo_env.envs.config import EnvConfig
from servo_env.envs.interface import (
    NOMINAL_TUNING,
    OBS_BOUND,
    OMEGA_H,
    ActionMap,
    ControlInterface,
    ObservationLayout,
)
from servo_env.envs.intervals import (
    C_AMP,
    C_AMP_RATE,
    C_CEM,
    C_CIM,
    C_GAMMA,
    C_OFF,
    C_OFF_RATE,
    C_TEMP,
    C_TL,
    C_VAMP,
    C_VOFF,
    N_COL,
    build_table,
)
from servo_env.envs.pending import Pending, copy_rows
from servo_env.envs.reset import prepare_reset, reset_options
from servo_env.envs.spread import PlantSpread, make_spread, openings
from servo_env.model.integrator import PlantState, simulate
from servo_env.model.options import ModelOptions
from servo_env.model.packing import (
    P1,
    P2,
    P_CEM,
    P_CIM,
    P_GAMMA,
    P_PR,
    P_TL,
    P_X0,
    PHI,
    pack_params,
)
from servo_env.model.params import PlantParams
from servo_env.model.sensors import SensorModel, make_sensors
from servo_env.model.signals import (
    IN_AMP,
    IN_AMP_RATE,
    IN_OFF,
    IN_OFF_RATE,
    IN_T_REF,
    command_batch,
    pack_input,
)
from servo_env.scenarios.generators import ScenarioGenerator, make_generator
from servo_env.scenarios.scenario import Scenario


class EnvCore:
    """``n`` environments in numpy arrays: the one implementation behind every API.

    ``reset(idx, seeds, options)`` starts new episodes for the environments ``idx``;
    ``step(actions, idx=None)`` advances the environments ``idx`` (default all)
    by one control interval with one ``integrator.simulate`` call, returning
    observations, rewards and per-environment info arrays.  Each is
    ``commit(prepare_...(...))`` (module docstring): a call that raises has changed
    nothing.  What scores a step is the task's: :class:`TuningCore` (the zone atlas)
    and ``tracking.core.TrackingCore`` (the measured speed) fill in the hooks
    :meth:`_init_scoring`, :meth:`_make_interface`, :meth:`require_scenario` and
    :meth:`_score`.

    Seeding: environment ``b`` owns a generator ``rngs[b]`` made exactly as
    Gymnasium makes ``Env.np_random`` (``gymnasium.utils.seeding.np_random``).
    Each reset draws 256 bits from it into a ``SeedSequence`` and spawns three
    children: the scenario, the initial tuning and shaft angle, and the sensor
    noise; with a plant spread (``envs.spread``), a fourth: the valves' calibration.
    An environment's episodes therefore depend only on its own seed, whatever the
    batch it runs in.
    """

    def __init__(self, n: int, config: EnvConfig, atlas=None, *, max_steps: int | None = None):
        self.n = _int("num_envs", n, 1, 1 << 20)
        if not isinstance(config, EnvConfig):
            raise ValueError(f"config must be an EnvConfig; got {type(config).__name__}")
        self.cfg = cfg = config
        self.max_steps = max_steps
        self.sensors: SensorModel = make_sensors(cfg.sensors)
        self.spread: PlantSpread | None = make_spread(cfg.plant_spread)
        self.generator: ScenarioGenerator = make_generator(
            cfg.scenarios, waveform=cfg.waveform, frequency=cfg.frequency
        )
        base, model = self._init_scoring(atlas)
        self.dt = cfg.control_interval
        self.dt_star = OMEGA_H * self.dt
        self.m = m = cfg.n_samples
        self.actions = ActionMap.from_config(cfg)
        self.layout = ObservationLayout.from_config(cfg)
        self.interface = self._make_interface()
        self.rate = self.interface.step_limits
        self.prm = pack_params(
            n,
            base,
            config="new",
            x0=NOMINAL_TUNING[0],
            p_r=NOMINAL_TUNING[1],
            t_dcv=OMEGA_H * cfg.dcv_delay,
            **model.pack_kwargs(),
        )
        self.base = base
        self.inp = pack_input(n)
        self.state = PlantState(np.zeros((n, 4)))
        self.obs_dim = self.layout.frame_size
        self.obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        self.samples = np.zeros((n, m, 4))
        self.cmd = np.zeros((n, m))
        self.readings = np.zeros((n, m, 3))
        self.k = np.zeros(n, dtype=np.int64)
        self.u = np.zeros((n, 2))
        self.x0 = np.full(n, NOMINAL_TUNING[0])
        self.pr = np.full(n, NOMINAL_TUNING[1])
        # each episode's valve calibration factors (1 + d_x0, 1 + d_p_r): envs.spread
        self.calibration = np.ones((n, 2))
        self.n_clipped = np.zeros(n, dtype=np.int64)
        self.angle = np.zeros(n)
        self.table = np.zeros((n, cfg.horizon + 1, N_COL))
        self.scenarios: list[Scenario | None] = [None] * n
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.noise_rngs: list[np.random.Generator | None] = [None] * n
        self.started = np.zeros(n, dtype=bool)
        self._offsets = np.arange(1, m + 1) * (self.dt_star / m)
        self._ar = np.arange(n)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (self.obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    # ------------------------------------------------------------------ the task's hooks
    def _init_scoring(self, atlas) -> tuple[PlantParams, ModelOptions]:
        """Set up what scores a step; the plant's base parameters and model options.

        Called once from ``__init__``, after the config, sensors and scenario generator
        are set and before the plant's rows are packed.  ``atlas`` is the constructor's.
        """
        raise NotImplementedError

    def _make_interface(self) -> ControlInterface:
        """The task's :class:`~servo_env.envs.interface.ControlInterface` (after scoring)."""
        raise NotImplementedError

    def require_scenario(self, sc: Scenario, what: str) -> None:
        """``ValueError`` naming ``what`` if the task cannot score scenario ``sc``."""
        raise NotImplementedError

    def _score(self, prm, row, travel, warmup) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The interval's rewards and the task's own entries of ``info``.

        ``prm`` the applied parameter rows, ``row`` the interval's table rows (the true
        condition), ``travel`` the set-points' travel; the warm-up of a reset scores 0.
        """
        raise NotImplementedError

    def _build_table(self, sc: Scenario, rows: int) -> np.ndarray:
        """Rows ``0..rows-1`` for intervals ``k = -1, 0, ...`` (row 0: the warm-up)."""
        return build_table(sc, rows, self.dt, self.base)

    def _grown_table(self, need: int) -> np.ndarray:
        """The scenario tables grown to ``need`` rows (an episode run past its horizon)."""
        new = max(need, 2 * self.table.shape[1])
        if not getattr(self, "_warned_horizon", False):
            warnings.warn(
                f"episode ran past horizon={self.cfg.horizon} steps; the scenario's "
                "final condition holds (pass horizon= to match max_episode_steps)",
                stacklevel=4,
            )
        table = np.zeros((self.n, new, N_COL))
        for b in range(self.n):
            sc = self.scenarios[b]
            if sc is not None:
                table[b] = self._build_table(sc, new)
        return table

    def schedule(self, steps: int) -> np.ndarray:
        """The true condition of every environment's last interval and its next ``steps``.

        A simulator's privilege, for clairvoyant yardsticks (``zone-planner``): the
        scenario tables' rows ``k .. k + steps`` (``k`` the steps taken; row ``k`` is the
        interval just run, the warm-up after a reset), past the table the scenario's
        final condition, as :meth:`prepare_step` would meet them.  ``(n, steps + 1, 4)``:
        ``v_off``, ``v_amp``, ``t_l``, oil temperature.
        """
        steps = _int("steps", steps, 1, 10**6)
        if not self.started.all():
            raise ResetNeededError("reset() must be called before schedule()")
        need = int(self.k.max()) + steps + 1
        table = self.table if need <= self.table.shape[1] else self._grown_table(need)
        rows = self.k[:, None] + np.arange(steps + 1)[None, :]
        return table[self._ar[:, None], rows][..., [C_VOFF, C_VAMP, C_TL, C_TEMP]]

    def check_idx(self, idx) -> np.ndarray:
        """``idx`` as distinct environment indices in ``[0, n)``, at least one; or ValueError."""
        a = np.asarray(idx)
        if (
            a.ndim != 1
            or a.size == 0
            or a.dtype.kind not in "iu"
            or a.min() < 0
            or a.max() >= self.n
            or np.unique(a).size != a.size
        ):
            raise ValueError(
                f"environment indices must be distinct integers in [0, {self.n - 1}]"
                f", at least one; got {idx!r}"
            )
        return a.astype(np.int64, copy=False)

    # ------------------------------------------------------------------ public calls
    def reset(self, idx, seeds=None, options=None):
        """Start new episodes for the environments ``idx``; see :meth:`prepare_reset`."""
        return self.commit(self.prepare_reset(idx, seeds, options))

    def step(self, actions, idx=None):
        """Advance the environments ``idx`` (default all); see :meth:`prepare_step`."""
        return self.commit(self.prepare_step(actions, idx))

    def commit(self, *pending: Pending | None):
        """Apply computed calls in order (assignments only); returns the last one's ``out``.

        Pending calls made from the same core state must concern disjoint
        environments, except that a reset may follow a step of the same
        environments (a same-step autoreset): the reset's rows then win.
        """
        calls = [p for p in pending if p is not None]
        for p in calls:
            self.observe(p)
        out = None
        for p in calls:
            sel = p.sel
            full = isinstance(sel, slice)
            if p.table is not None:
                self.table = p.table
            if p.warned:
                self._warned_horizon = True
            for name, v in p.rows.items():
                if full:
                    setattr(self, name, v)
                else:
                    getattr(self, name)[sel] = v
            st = self.state
            y, aux, t = p.state
            if full:
                st.y, st.aux, st.t = y, aux, t
            else:
                st.y[sel], st.aux[sel], st.t[sel] = y, aux, t
            if p.lists is not None:
                ids = self._ar[sel]
                for name, vals in p.lists.items():
                    target = getattr(self, name)
                    for b, v in zip(ids, vals, strict=True):
                        target[b] = v
            if p.tables is not None:
                tabs = p.tables
                if tabs.shape[1] != self.table.shape[1]:  # a step in this commit grew them
                    # a reset's pending call sets lists with tables
                    scens = cast("dict[str, list[Scenario]]", p.lists)["scenarios"]
                    tabs = np.stack([self._build_table(sc, self.table.shape[1]) for sc in scens])
                self.table[sel] = tabs
            out = p.out
        return out

    # ------------------------------------------------------------------ reset
    def prepare_reset(self, idx, seeds=None, options=None, rngs=None) -> Pending:
        """New episodes for the environments ``idx``, computed, not applied.

        ``envs.reset.prepare_reset`` (seeds, options, the generators drawn from).
        """
        return prepare_reset(self, idx, seeds, options, rngs)

    def check_reset_options(self, idx, options):
        """Per-index scenario (``None``: draw one) and initial tuning, validated.

        See ``envs.reset.reset_options``.
        """
        return reset_options(self, idx, options)

    # ------------------------------------------------------------------ step
    def _prm_rows(self, sel, row, x0, pr, calibration):
        """New parameter rows for ``sel``: ``row``'s condition, tuning ``(x0, pr)``, sag.

        With a plant spread, the valves open at ``spread.openings`` of the set-points and
        ``calibration`` ``(len, 2)``; without, at the set-points (the same bits as before).
        """
        prm = copy_rows(self.prm, sel)
        prm[:, P_GAMMA] = row[:, C_GAMMA]
        prm[:, P_CIM] = row[:, C_CIM]
        prm[:, P_CEM] = row[:, C_CEM]
        prm[:, P_TL] = row[:, C_TL]
        p_eff = pr * self.actions.sag_factor(row[:, C_VAMP])
        if self.spread is None:
            prm[:, P_X0] = x0
            prm[:, P_PR] = p_eff
        else:
            prm[:, P_X0], prm[:, P_PR] = openings(x0, p_eff, calibration)
        return prm

    def prepare_step(self, actions, idx=None, *, checked=False) -> Pending:
        """One interval for the environments ``idx`` (default all), computed, not applied.

        ``actions`` real numbers of shape exactly ``(len(idx), 2)`` (``(n, 2)`` for
        all), finite; out-of-box values are clipped and counted.  Anything else
        raises ``ValueError``, a step before the environment's first reset
        ``checks.ResetNeededError``.  The committed ``obs`` is the core's own array
        for the full batch (copy it before keeping it).  ``checked=True`` skips the
        action check for a caller (the vector envs) that has just made it.
        """
        sel: slice | np.ndarray
        if idx is None:
            sel, count = slice(None), self.n
        else:
            sel = self.check_idx(idx)
            count = len(sel)
        # ``checked``: a float64 array the caller has just passed through check_actions.
        a = actions if checked else check_actions(actions, (count, 2))
        if not self.started[sel].all():
            raise ResetNeededError("reset() must be called before step()")
        ac = np.clip(a, -1.0, 1.0)
        nclip = np.count_nonzero(ac != a, axis=1)
        u_old = self.u[sel]
        x0_new, pr_new, u_new = self.actions.reach(ac, self.x0[sel], self.pr[sel], self.rate)
        travel = self.actions.travel(u_new, u_old)
        kk = self.k[sel] + 1
        table = self.table
        if int(kk.max()) + 1 > table.shape[1]:
            table = self._grown_table(int(kk.max()) + 1)
        row = table[self._ar[sel], kk]
        st = self.state
        p = self._compute(
            sel,
            row,
            x0_new,
            pr_new,
            u_new,
            travel,
            nclip,
            kk,
            self.n_clipped[sel] + nclip,
            copy_rows(st.y, sel),
            copy_rows(st.aux, sel),
            st.t[sel],
            copy_rows(self.angle, sel),
            [self.noise_rngs[b] for b in self._ar[sel]] if self.sensors.enabled else None,
            copy_rows(self.inp, sel),
            self.calibration[sel],
            warmup=False,
        )
        if table is not self.table:
            p.table, p.warned = table, True
        return p

    def _compute(
        self,
        sel,
        row,
        x0,
        pr,
        u,
        travel,
        nclip,
        k,
        n_clipped,
        y,
        aux,
        t,
        angle,
        noise_rngs,
        inp,
        calibration,
        warmup,
    ):
        """Advance private copies of rows ``sel`` by one interval; a :class:`Pending`.

        ``y, aux, angle, inp`` must be private (they are written; ``t`` is only read);
        ``row`` is the interval's table row.  Everything here may raise (the plant, the reward
        function) and touches nothing of the core; the sensor readings, whose noise
        draws advance the environments' generators, are left to :meth:`observe`.
        """
        cfg = self.cfg
        m = self.m
        prm = self._prm_rows(sel, row, x0, pr, calibration)
        inp[:, IN_OFF] = row[:, C_OFF]
        inp[:, IN_OFF_RATE] = row[:, C_OFF_RATE]
        inp[:, IN_AMP] = row[:, C_AMP]
        inp[:, IN_AMP_RATE] = row[:, C_AMP_RATE]
        inp[:, IN_T_REF] = t
        st = PlantState.__new__(PlantState)
        st.y, st.aux, st.t = y, aux, t.copy()
        prev_phi = y[:, PHI].copy()
        samples = simulate(
            st, prm, inp, self.dt_star, m, rtol=cfg.rtol, atol=cfg.atol, num_threads=cfg.num_threads
        )
        ts = t[:, None] + self._offsets[None, :]
        ts[:, -1] = t + m * (self.dt_star / m)
        cmd = command_batch(ts, inp)
        reward, scored = self._score(prm, row, travel, warmup)
        count = len(reward)
        terminated = np.zeros(count, dtype=bool)
        if self.max_steps is None or warmup:
            truncated = np.zeros(count, dtype=bool)
        else:
            truncated = k >= self.max_steps
        info = {
            **scored,
            "v_off": row[:, C_VOFF],
            "v_amp": row[:, C_VAMP],
            "t_l": row[:, C_TL],
            "temperature": row[:, C_TEMP],
            "x0": np.array(x0, dtype=np.float64),
            "p_r": np.array(pr, dtype=np.float64),
            # travel and nclip are fresh arrays that nothing else holds: no copies
            "p_r_effective": prm[:, P_PR].copy(),
            "travel": travel,
            "action_clipped": nclip,
            "n_clipped": n_clipped.copy(),
            "time": k * self.dt,
            "step": k.copy(),
        }
        if self.spread is not None:
            info["x0_calibration"] = calibration[:, 0].copy()
            info["p_r_calibration"] = calibration[:, 1].copy()
        rows = {
            "x0": x0,
            "pr": pr,
            "u": u,
            "prm": prm,
            "inp": inp,
            "samples": samples,
            "cmd": cmd,
            "angle": angle,
            "k": k,
            "n_clipped": n_clipped,
            "calibration": calibration,
        }
        p = Pending(sel, rows, (st.y, st.aux, st.t), (None, reward, terminated, truncated, info))
        p.sensed = (prev_phi, noise_rngs, row)
        return p

    def observe(self, p: Pending) -> None:
        """Take ``p``'s readings and make its observations (done by :meth:`commit` if not yet).

        This is where the sensor noise is drawn from the environments' own generators:
        it cannot fail, so it is done only once every pending call of a commit has been
        computed (a vector step that autoresets prepares the step, then the resets,
        then observes: a reset that fails leaves the noise generators untouched).
        """
        if p.sensed is None:
            return
        prev_phi, noise_rngs, row = p.sensed
        m = self.m
        samples, cmd, u = p.rows["samples"], p.rows["cmd"], p.rows["u"]
        if self.sensors.enabled:
            readings = self.sensors.measure(
                samples, prev_phi, p.rows["angle"], self.dt_star / m, noise_rngs
            )
        else:
            readings = samples[:, :, [PHI, P1, P2]]
        obs = self.layout.encode(
            readings, cmd, u, row[:, C_TEMP], np.empty((len(samples), self.obs_dim), np.float32)
        )
        p.rows["readings"], p.rows["obs"] = readings, obs
        p.out = (obs, *p.out[1:])
        p.sensed = None


class CoreInterface:
    """The ``interface`` of an env over a core ``_core``: the single env and both vector envs."""

    _core: EnvCore

    @property
    def interface(self) -> ControlInterface:
        """The env's interface (:class:`~servo_env.envs.interface.ControlInterface`).

        Action map, observation layout and config; ServoTuning's
        (:class:`~servo_env.envs.interface.EnvInterface`) adds its reward and atlas.
        """
        return self._core.interface
