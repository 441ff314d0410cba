"""ServoTuning-v0: online tuning of the new configuration, single and batched.

:class:`TuningCore` is the one implementation: ``n`` environments held in numpy
arrays, advanced by one call of the plant core (``plant.simulate``) per step and
scored by one batched atlas lookup.  :class:`ServoTuningEnv` is the Gymnasium
environment (a core with ``n = 1``); ``vec_env.ServoTuningVectorEnv`` and
``sb3_vec_env.ServoTuningVecEnv`` are the vector environments (a core with
``n = num_envs``).  The options common to all three are :class:`EnvConfig`.

Design choices (each also stated where it is implemented):

* **Time.**  A step is one control interval, default 0.1 s of rig time, i.e.
  ``t* = omega_h 0.1 = 13.87`` (``omega_h = 138.7 rad/s``).  Episode time
  ``t = 0`` is the first observation; the plant is started at rest at the
  static equilibrium for the command's offset at ``t = -dt`` and run through one
  warm-up interval so that the first observation holds real samples.
* **Independence.**  Every per-environment computation (equilibrium, plant,
  lookup, noise) depends only on that environment's own data, so an environment
  gives the same trajectory bit for bit alone or in any batch.
* **Command.**  ``v_i = v_off(t) + v_amp(t) s(w* t* + phase)`` with absolute
  ``t*``, so the waveform's phase is continuous across steps; offset and
  amplitude ramps are integrated exactly (``signals.py``).  Scenario breakpoints
  are on the control-interval grid; a user scenario's breakpoint inside an
  interval takes effect at the next boundary.
* **Plant parameters** are held constant over an interval at the interval's
  midpoint values: ``t_l`` and, through the oil temperature,
  ``gamma``, ``c_im``, ``c_em`` (``oil.params_at_temperature``); ``alpha``,
  ``tau_v`` and the model options (``model_options.ModelOptions``: the pressure
  floor, ``delta``, ``phi_eps``) are those the atlas was computed with.  The
  default model is the thesis's equations (no pressure floor);
  ``cavitation=True`` takes the vacuum-floored plant and its own shipped atlas,
  and an atlas of the other model is refused.
* **Set-points.**  Action ``a in [-1, 1]^2`` maps to ``x0`` log-uniformly on
  ``x0_range`` (gain and peak are smooth in ``log x0``) and to ``p_r`` linearly
  on ``p_r_range``; optional rate limits move each set-point by at most
  ``rate * dt`` per step; the applied set-point holds through the interval.
* **Relief sag** (optional, ``MODEL.md``: the setting sagged about 6 % under an
  oscillating flow): while ``v_amp > 0`` the relief valve opens at
  ``(1 - relief_sag) p_r``; plant and reward both see the sagged value.
* **Reward condition.**  The reward and ``info`` use the condition at the
  interval's midpoint (the condition the applied tuning faced, not a jump the
  tuner could not have seen coming) and the applied (sagged) tuning.
* **Integration tolerance** ``rtol = 1e-6``, ``atol = 1e-8`` (the plant's own
  default is 1e-7/1e-9): observations differ from the tighter run by ~1e-6, far
  below any sensor, at a quarter less work.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, fields
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from .atlas import AXES, Atlas
from .equilibrium import equilibrium
from .lookup import AtlasLookup
from .oil import T_NOMINAL, viscosity_ratio
from .params import RigParams
from .plant import (
    A_H,
    A_ROUTE,
    A_TIMER,
    P_CEM,
    P_CIM,
    P_GAMMA,
    P_PR,
    P_TL,
    P_X0,
    PHI,
    X_V,
    PlantState,
    pack_params,
    simulate,
)
from .reward import RewardFunction, make_reward
from .scenario import FixedScenarios, Scenario, ScenarioGenerator, make_generator
from .sensors import SensorModel, make_sensors
from .signals import (
    CONST,
    IN_AMP,
    IN_AMP_RATE,
    IN_KIND,
    IN_OFF,
    IN_OFF_RATE,
    IN_PHASE,
    IN_T_REF,
    IN_W,
    KINDS,
    command_batch,
    pack_input,
)

RIG = RigParams()
OMEGA_H = RIG.omega_h

# Observation normalisation: element = (value - centre) / scale.
PHI_CENTRE, PHI_SCALE = 0.25, 0.25  # speed phi in [0, 0.5] -> [-1, 1]
P_CENTRE, P_SCALE = 0.5, 0.5  # pressure p in [0, 1] -> [-1, 1]
CMD_CENTRE, CMD_SCALE = 0.2, 0.25  # command i in [-0.05, 0.45] -> [-1, 1]
T_SCALE = 15.0  # temperature (T - 45) / 15: 30-60 degC -> [-1, 1]
OBS_BOUND = 10.0  # observations are clipped to [-10, 10] (never reached by default)

NOMINAL_TUNING = (0.379, 0.1)  # the thesis's "desirable" tuning: 5 turns, 100 psi

# Scenario table columns (one row per control interval; row 0 is the warm-up).
(C_OFF, C_OFF_RATE, C_AMP, C_AMP_RATE, C_VOFF, C_VAMP, C_TL, C_TEMP, C_GAMMA, C_CIM,
 C_CEM) = range(11)
N_COL = 11


def _positive(name, v, hi=math.inf, lo=0.0, lo_open=True):
    ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) \
        and math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        lb = "(" if lo_open else "["
        raise ValueError(f"{name} must be in {lb}{lo:g}, {hi:g}]; got {v!r}")
    return float(v)


def _int(name, v, lo, hi):
    if not (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and lo <= v <= hi):
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}]; got {v!r}")
    return int(v)


@dataclass(frozen=True)
class EnvConfig:
    """Options of ServoTuning-v0 (single and vector); invalid values raise ``ValueError``.

    Attributes
    ----------
    control_interval : rig seconds per step, in (0, 1]; default 0.1 (``t*`` 13.87).
    n_samples : samples of speed, pressures and command per interval, in [1, 256];
        default 16 (every 6.25 ms, ``t*`` 0.87).
    horizon : scenario length in steps, in [1, 10**6]; default 200 (20 s of rig
        time).  Equal to the registered ``max_episode_steps``; past it the
        condition holds.
    scenarios : the scenario generator: ``"random"`` (default,
        ``scenario.RandomScenarios``), ``"nominal"`` (the same with the oil at
        45 degC), a ``ScenarioGenerator``, a list of ``Scenario`` or a scenario
        file (a fixed set).
    waveform : with ``"random"``/``"nominal"``: ``"sine"`` (default), ``"square"``,
        ``"two_step"`` or a tuple to draw from.
    frequency : with ``"random"``/``"nominal"``: input ``w*``, a value or a
        ``(min, max)`` range drawn log-uniformly; default (0.2, 1.0).
    reward : ``"zone_margin"`` (default), ``"gain_subject_to_peak"`` or a
        ``reward.RewardFunction``.
    x0_range : ``(min, max)`` of the metering orifice ``x0``, within the atlas's;
        default (0.05, 1.5).
    p_r_range : ``(min, max)`` of the relief setting ``p_r``, within the atlas's;
        default (0.0, 0.5).
    rate_limits : ``None`` (default) or ``(x0 per s, p_r per s)``, each > 0 (may
        be ``inf``): the most a set-point moves in one second (a motorised needle
        valve and a relief valve cannot jump).
    sensors : ``None``/``"ideal"`` (default), ``"rig"``, a dict or a
        ``sensors.SensorModel``.
    relief_sag : fractional sag of the relief setting under oscillating flow, in
        [0, 0.5); default 0 (the rig's was about 0.06).
    dcv_delay : DCV switching delay in s, in [0, 0.05]; default 0 (ideal switch;
        the rig's was 4-12 ms).  Matters only for commands that cross zero.
    initial_tuning : ``"random"`` (default: uniform in the action box),
        ``"nominal"`` (``x0`` 0.379, ``p_r`` 0.1) or an ``(x0, p_r)`` pair.
    observe_temperature : append the oil temperature to the observation
        (default ``False``: the tuner must infer the drift from the response).
    cavitation : ``False`` (default): the thesis's equations, no pressure floor;
        ``True``: both chambers floored at vacuum (``plant.py``), scored by the
        atlas of that model (``servo_env/data/atlas_cavitation.npz`` by default).
    rtol, atol : integrator tolerances, in (0, 1e-2]; defaults 1e-6 and 1e-8.
    num_threads : numba threads the plant core may use for this batch, an integer in
        [1, ``numba.config.NUMBA_NUM_THREADS``] or ``None`` (whatever
        ``numba.get_num_threads()`` says at each step).  Default 1: numba's OpenMP
        layer stalls when a core is busy (measured on 2 cores with one loaded: 7 ms
        instead of 34 us per plant call), which is the usual case in training, where
        the policy's torch threads share the cores; a wide batch on otherwise idle
        cores gains up to the core count from ``num_threads=None``.
    """

    control_interval: float = 0.1
    n_samples: int = 16
    horizon: int = 200
    scenarios: object = "random"
    waveform: object = None
    frequency: object = None
    reward: object = "zone_margin"
    x0_range: tuple = (0.05, 1.5)
    p_r_range: tuple = (0.0, 0.5)
    rate_limits: object = None
    sensors: object = None
    relief_sag: float = 0.0
    dcv_delay: float = 0.0
    initial_tuning: object = "random"
    observe_temperature: bool = False
    cavitation: bool = False
    rtol: float = 1e-6
    atol: float = 1e-8
    num_threads: object = 1

    def __post_init__(self):
        _positive("control_interval", self.control_interval, 1.0)
        _int("n_samples", self.n_samples, 1, 256)
        _int("horizon", self.horizon, 1, 10**6)
        _positive("rtol", self.rtol, 1e-2)
        _positive("atol", self.atol, 1e-2)
        _positive("relief_sag", self.relief_sag, 0.499999, lo_open=False)
        _positive("dcv_delay", self.dcv_delay, 0.05, lo_open=False)
        for name, lo_ok in (("x0_range", 0.0), ("p_r_range", -1e-300)):
            r = getattr(self, name)
            try:
                a, b = (float(v) for v in r)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a (min, max) pair; got {r!r}") from None
            if not (math.isfinite(a) and math.isfinite(b) and a > lo_ok and a < b):
                raise ValueError(f"{name} must be a (min, max) pair with "
                                 f"{'0 < ' if name == 'x0_range' else '0 <= '}min < max; "
                                 f"got {r!r}")
        if self.rate_limits is not None:
            try:
                rx, rp = (float(v) for v in self.rate_limits)
            except (TypeError, ValueError):
                raise ValueError("rate_limits must be None or (x0 per s, p_r per s), each in "
                                 f"(0, inf]; got {self.rate_limits!r}") from None
            if not (rx > 0 and rp > 0):
                raise ValueError("rate_limits must be None or (x0 per s, p_r per s), each in "
                                 f"(0, inf]; got {self.rate_limits!r}")
        for name in ("observe_temperature", "cavitation"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool; got {getattr(self, name)!r}")
        it = self.initial_tuning
        if not (isinstance(it, str) and it in ("random", "nominal")):
            try:
                x, p = (float(v) for v in it)
            except (TypeError, ValueError):
                raise ValueError("initial_tuning must be 'random', 'nominal' or an (x0, p_r) "
                                 f"pair within x0_range and p_r_range; got {it!r}") from None
            if not (self.x0_range[0] <= x <= self.x0_range[1]
                    and self.p_r_range[0] <= p <= self.p_r_range[1]):
                raise ValueError("initial_tuning must be 'random', 'nominal' or an (x0, p_r) "
                                 f"pair within x0_range {self.x0_range} and p_r_range "
                                 f"{self.p_r_range}; got {it!r}")
        if self.num_threads is not None:
            _int("num_threads", self.num_threads, 1, numba.config.NUMBA_NUM_THREADS)
        make_reward(self.reward)
        make_sensors(self.sensors)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


_ATLAS_CACHE: dict = {}


def resolve_atlas(atlas, cavitation: bool = False) -> Atlas:
    """An :class:`Atlas` from ``None`` (the shipped one of the model), a path or an ``Atlas``.

    ``cavitation`` picks which shipped atlas ``None`` means.  Loaded files are
    cached by path and modification time (an atlas is read-only).
    """
    if isinstance(atlas, Atlas):
        return atlas
    from .atlas import default_path

    path = default_path(cavitation) if atlas is None else Path(atlas)
    if not path.exists():
        raise ValueError(f"atlas file {path} does not exist (build it with "
                         "`python -m servo_env.atlas`, or pass atlas=<path or Atlas>)")
    key = (str(path.resolve()), path.stat().st_mtime_ns)
    if key not in _ATLAS_CACHE:
        _ATLAS_CACHE[key] = Atlas.load(path)
    return _ATLAS_CACHE[key]


class TuningCore:
    """``n`` tuning environments in numpy arrays: the single implementation behind every API.

    ``reset(idx, seeds, options)`` starts new episodes for the environments ``idx``;
    ``step(actions, idx=None)`` advances the environments ``idx`` (default all)
    by one control interval with one ``plant.simulate`` call and one atlas
    lookup, returning observations, rewards and per-environment info arrays.

    Seeding: environment ``b`` owns a generator ``rngs[b]`` made exactly as
    Gymnasium makes ``Env.np_random`` (``gymnasium.utils.seeding.np_random``).
    Each reset draws 256 bits from it into a ``SeedSequence`` and spawns three
    children: the scenario, the initial tuning and shaft angle, and the sensor
    noise.  An environment's episodes therefore depend only on its own seed,
    whatever the batch it runs in.
    """

    def __init__(self, n: int, config: EnvConfig, atlas=None, *, max_steps: int | None = None):
        self.n = _int("num_envs", n, 1, 1 << 20)
        self.cfg = cfg = config
        self.atlas = resolve_atlas(atlas, cfg.cavitation)
        if self.atlas.model.cavitation != cfg.cavitation:
            raise ValueError(
                f"the env's model has cavitation={cfg.cavitation} but the atlas was computed "
                f"with cavitation={self.atlas.model.cavitation} ({self.atlas.model.label()}): "
                "the reward would score another plant.  Pass an atlas of the same model "
                "(python -m servo_env.atlas --out FILE"
                f"{' --cavitation' if cfg.cavitation else ''}) or leave atlas=None")
        self.lookup = AtlasLookup(self.atlas)
        self.max_steps = max_steps
        self.reward_fn: RewardFunction = make_reward(cfg.reward)
        self.sensors: SensorModel = make_sensors(cfg.sensors)
        self.generator: ScenarioGenerator = make_generator(cfg.scenarios, waveform=cfg.waveform,
                                                           frequency=cfg.frequency)
        self._check_bounds()
        self.dt = cfg.control_interval
        self.dt_star = OMEGA_H * self.dt
        self.m = m = cfg.n_samples
        self.lx = (math.log(cfg.x0_range[0]), math.log(cfg.x0_range[1]))
        self.pr_lim = (float(cfg.p_r_range[0]), float(cfg.p_r_range[1]))
        if cfg.rate_limits is None:
            self.rate = None
        else:
            self.rate = (float(cfg.rate_limits[0]) * self.dt, float(cfg.rate_limits[1]) * self.dt)
        base = self.atlas.params()
        self.prm = pack_params(n, base, config="new", x0=NOMINAL_TUNING[0], p_r=NOMINAL_TUNING[1],
                               t_dcv=OMEGA_H * cfg.dcv_delay, **self.atlas.model.pack_kwargs())
        self.base = base
        self.inp = pack_input(n)
        self.state = PlantState(np.zeros((n, 4)))
        self.obs_dim = 4 * m + 2 + (1 if cfg.observe_temperature else 0)
        self.obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        self.samples = np.zeros((n, m, 4))
        self.cmd = np.zeros((n, m))
        self.readings = np.zeros((n, m, 3))
        self.k = np.zeros(n, dtype=np.int64)
        self.u = np.zeros((n, 2))
        self.x0 = np.full(n, NOMINAL_TUNING[0])
        self.pr = np.full(n, NOMINAL_TUNING[1])
        self.n_clipped = np.zeros(n, dtype=np.int64)
        self.angle = np.zeros(n)
        self.table = np.zeros((n, cfg.horizon + 1, N_COL))
        self.scenarios: list[Scenario | None] = [None] * n
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.noise_rngs: list[np.random.Generator | None] = [None] * n
        self.started = np.zeros(n, dtype=bool)
        self._offsets = (np.arange(1, m + 1) * (self.dt_star / m))
        self._ar = np.arange(n)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (self.obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    # ------------------------------------------------------------------ setup helpers
    def _check_bounds(self):
        b = self.atlas.bounds
        cfg = self.cfg
        tol = 1e-9
        for name, (lo, hi) in (("x0_range", cfg.x0_range), ("p_r_range", cfg.p_r_range)):
            alo, ahi = b[name[:-6]]
            if lo < alo - tol or hi > ahi + tol:
                raise ValueError(f"{name} must lie within the atlas's [{alo:g}, {ahi:g}] "
                                 f"(the reward is only known there); got {(lo, hi)}")
        gb = self.generator.bounds()
        for ch in (*AXES[2:], "v_amp"):
            if ch not in gb:
                raise ValueError(f"scenario generator bounds() must give {ch!r}")
            lo, hi = gb[ch]
            alo, ahi = b[ch]
            if lo < alo - tol or hi > ahi + tol:
                raise ValueError(f"scenarios: {ch} ranges over [{lo:g}, {hi:g}], outside the "
                                 f"atlas's [{alo:g}, {ahi:g}] where the reward is known")

    def x0_of(self, u):
        """Action coordinate -> ``x0`` (log-uniform on ``x0_range``)."""
        return np.exp(self.lx[0] + 0.5 * (np.asarray(u) + 1.0) * (self.lx[1] - self.lx[0]))

    def pr_of(self, u):
        """Action coordinate -> ``p_r`` (linear on ``p_r_range``)."""
        lo, hi = self.pr_lim
        return lo + 0.5 * (np.asarray(u) + 1.0) * (hi - lo)

    def u_of(self, x0, pr):
        """``(x0, p_r)`` -> action coordinates."""
        ux = 2.0 * (np.log(x0) - self.lx[0]) / (self.lx[1] - self.lx[0]) - 1.0
        up = 2.0 * (np.asarray(pr) - self.pr_lim[0]) / (self.pr_lim[1] - self.pr_lim[0]) - 1.0
        return ux, up

    def _build_table(self, sc: Scenario, rows: int) -> np.ndarray:
        """Rows ``0..rows-1`` for intervals ``k = -1, 0, ...`` (row 0: the warm-up)."""
        k = np.arange(-1, rows - 1)
        t0 = k * self.dt
        tm = t0 + 0.5 * self.dt
        # Start-of-interval values on the segment the interval lies in (a breakpoint that
        # rounding put a hair after the boundary still counts as on it).
        tq = t0 + 1e-9 * self.dt
        v0 = sc.values(tq)
        r0 = sc.rates(tq)
        vm = sc.values(tm)
        tab = np.empty((rows, N_COL))
        off, amp = v0["v_off"], v0["v_amp"]
        off_rate, amp_rate = r0["v_off"] / OMEGA_H, r0["v_amp"] / OMEGA_H
        if sc.waveform == "two_step":
            s = np.where(np.sin(np.pi * tm / sc.hold + sc.phase) >= 0.0, 1.0, -1.0)
            tab[:, C_OFF] = off + s * amp
            tab[:, C_OFF_RATE] = off_rate + s * amp_rate
            tab[:, C_AMP] = 0.0
            tab[:, C_AMP_RATE] = 0.0
        else:
            tab[:, C_OFF] = off
            tab[:, C_OFF_RATE] = off_rate
            tab[:, C_AMP] = amp
            tab[:, C_AMP_RATE] = amp_rate
        tab[:, C_VOFF] = vm["v_off"]
        tab[:, C_VAMP] = vm["v_amp"]
        tab[:, C_TL] = vm["t_l"]
        tab[:, C_TEMP] = vm["temperature"]
        r = viscosity_ratio(vm["temperature"])
        tab[:, C_GAMMA] = self.base.gamma * r
        tab[:, C_CIM] = self.base.c_im / r
        tab[:, C_CEM] = self.base.c_em / r
        return tab

    def _ensure_rows(self, need: int):
        """Grow the scenario tables to ``need`` rows (an episode run past its horizon)."""
        cap = self.table.shape[1]
        if need <= cap:
            return
        new = max(need, 2 * cap)
        if not getattr(self, "_warned_horizon", False):
            warnings.warn(f"episode ran past horizon={self.cfg.horizon} steps; the scenario's "
                          "final condition holds (pass horizon= to match max_episode_steps)",
                          stacklevel=3)
            self._warned_horizon = True
        table = np.zeros((self.n, new, N_COL))
        for b in range(self.n):
            if self.scenarios[b] is not None:
                table[b] = self._build_table(self.scenarios[b], new)
        self.table = table

    # ------------------------------------------------------------------ reset
    def reset(self, idx, seeds=None, options=None):
        """Start new episodes for the environments ``idx`` (array of indices).

        ``seeds``: ``None`` or one seed (``int`` or ``None``) per index.  ``options``:
        ``"scenario"`` (a ``Scenario``, an index into a fixed set, or a list of
        either, one per index) and ``"initial_tuning"`` (as in :class:`EnvConfig`).
        Returns the info arrays of the reset environments.
        """
        idx = np.asarray(idx, dtype=np.int64)
        options = options or {}
        seeds = [None] * len(idx) if seeds is None else list(seeds)
        if len(seeds) != len(idx):
            raise ValueError(f"seeds must have one entry per environment ({len(idx)})")
        scen_opt = options.get("scenario")
        if isinstance(scen_opt, (list, tuple)):
            if len(scen_opt) != len(idx):
                raise ValueError(f"options['scenario'] list must have one entry per "
                                 f"environment reset ({len(idx)})")
            scen_list = list(scen_opt)
        else:
            scen_list = [scen_opt] * len(idx)
        # Validate every option before anything changes.
        scen_list = [self._resolve_scenario(sc) for sc in scen_list]
        tuning_opt = options.get("initial_tuning", self.cfg.initial_tuning)
        if tuning_opt is not self.cfg.initial_tuning:
            EnvConfig(x0_range=self.cfg.x0_range, p_r_range=self.cfg.p_r_range,
                      initial_tuning=tuning_opt)  # validates
        rows = self.table.shape[1]
        u0 = np.empty((len(idx), 2))
        for j, b in enumerate(idx):
            if seeds[j] is not None:
                self.rngs[b] = seeding.np_random(int(seeds[j]))[0]
            elif self.rngs[b] is None:
                self.rngs[b] = seeding.np_random()[0]
            ss = np.random.SeedSequence(
                [int(v) for v in self.rngs[b].integers(0, 2**32, size=8, dtype=np.uint64)])
            s_scen, s_init, s_noise = ss.spawn(3)
            sc = scen_list[j]
            if sc is None:
                sc = self.generator.sample(np.random.default_rng(s_scen),
                                           self.cfg.horizon * self.dt, self.dt)
            self.scenarios[b] = sc
            init = np.random.default_rng(s_init)
            ur = init.uniform(-1.0, 1.0, 2)
            self.angle[b] = init.uniform(0.0, 2 * np.pi)
            # The noise stream is spawned either way (so the other two do not depend on
            # the sensors); its generator is built only if something draws from it.
            self.noise_rngs[b] = np.random.default_rng(s_noise) if self.sensors.enabled else None
            if isinstance(tuning_opt, str):
                u0[j] = ur if tuning_opt == "random" else self.u_of(*NOMINAL_TUNING)
            else:
                u0[j] = self.u_of(float(tuning_opt[0]), float(tuning_opt[1]))
            self.table[b] = self._build_table(sc, rows)
            self.inp[b, IN_KIND] = CONST if sc.waveform == "two_step" else KINDS[sc.waveform]
            self.inp[b, IN_W] = sc.w
            self.inp[b, IN_PHASE] = sc.phase
        u0 = np.clip(u0, -1.0, 1.0)
        self.u[idx] = u0
        self.x0[idx] = self.x0_of(u0[:, 0])
        self.pr[idx] = self.pr_of(u0[:, 1])
        self.k[idx] = 0
        self.n_clipped[idx] = 0
        self.started[idx] = True
        # Rest at the equilibrium for the warm-up's offset, at t* = -dt*.
        sel = slice(None) if np.array_equal(idx, np.arange(self.n)) else idx
        row = self.table[idx, 0]
        prm = self._params(sel, row)
        i0 = row[:, C_OFF]
        # One batched solve (closed form where Newton fails): ``equilibrium`` gives each
        # plant the same bits in any batch, so a start does not depend on batch-mates.
        y0 = equilibrium(prm, i0, on_failure="closed_form")
        st = self.state
        st.y[idx] = y0
        st.t[idx] = -self.dt_star
        st.aux[idx, A_ROUTE] = np.where(y0[:, X_V] >= 0, 1.0, -1.0)
        st.aux[idx, A_TIMER] = 0.0
        st.aux[idx, A_H] = 0.0
        return self._advance(sel, row, prm, self.u[sel], np.zeros(len(idx)),
                             np.zeros(len(idx), np.int64), warmup=True)

    def _resolve_scenario(self, sc):
        """``None`` (draw one), or a validated ``Scenario`` from a scenario or an index."""
        if sc is None:
            return None
        if isinstance(sc, (int, np.integer)) and not isinstance(sc, bool):
            if not isinstance(self.generator, FixedScenarios):
                raise ValueError("options['scenario'] may be an index only with a fixed "
                                 "scenario set")
            if not 0 <= sc < len(self.generator):
                raise ValueError(f"options['scenario'] must be in [0, "
                                 f"{len(self.generator) - 1}]; got {sc}")
            sc = self.generator[int(sc)]
        elif not isinstance(sc, Scenario):
            raise ValueError(f"options['scenario'] must be a Scenario or an index; got {sc!r}")
        self._check_scenario(sc)
        return sc

    def _check_scenario(self, sc: Scenario):
        b = self.atlas.bounds
        env = sc.envelope()
        for ch in (*AXES[2:], "v_amp"):
            lo, hi = env[ch]
            if lo < b[ch][0] - 1e-9 or hi > b[ch][1] + 1e-9:
                raise ValueError(f"scenario {sc.name!r}: {ch} ranges over [{lo:g}, {hi:g}], "
                                 f"outside the atlas's [{b[ch][0]:g}, {b[ch][1]:g}]")

    # ------------------------------------------------------------------ step
    def _params(self, sel, row):
        """Parameter rows for ``sel`` (a view for all, else a copy) with ``row``'s values."""
        prm = self.prm if isinstance(sel, slice) else self.prm[sel]
        prm[:, P_GAMMA] = row[:, C_GAMMA]
        prm[:, P_CIM] = row[:, C_CIM]
        prm[:, P_CEM] = row[:, C_CEM]
        prm[:, P_TL] = row[:, C_TL]
        prm[:, P_X0] = self.x0[sel]
        sag = np.where(row[:, C_VAMP] > 0.0, 1.0 - self.cfg.relief_sag, 1.0)
        prm[:, P_PR] = self.pr[sel] * sag
        return prm

    def step(self, actions, idx=None):
        """Advance environments ``idx`` (default all) by one interval.

        ``actions`` ``(len(idx), 2)`` in ``[-1, 1]``; a non-finite element raises
        ``ValueError`` before anything changes; others are clipped and counted.
        Returns ``(obs, reward, terminated, truncated, info)`` for ``idx``; ``obs``
        is a view of an internal buffer for the full batch.
        """
        sel = slice(None) if idx is None else np.asarray(idx, dtype=np.int64)
        count = self.n if idx is None else len(sel)
        a = np.asarray(actions, dtype=np.float64)
        if a.size != 2 * count:
            raise ValueError(f"actions must have shape ({count}, 2); got {np.shape(actions)}")
        a = a.reshape(count, 2)
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
            raise ValueError(f"action must be finite (NaN or inf in environment(s) "
                             f"{bad[:10].tolist()}): {a[bad[0]].tolist()}; nothing was changed")
        if not self.started[sel].all():
            raise RuntimeError("reset() must be called before step()")
        ac = np.clip(a, -1.0, 1.0)
        nclip = np.count_nonzero(ac != a, axis=1)
        u_old = self.u[sel]
        if self.rate is None:
            x0_new = self.x0_of(ac[:, 0])
            pr_new = self.pr_of(ac[:, 1])
            u_new = ac
        else:
            x0_old, pr_old = self.x0[sel], self.pr[sel]
            x0_new = x0_old + np.clip(self.x0_of(ac[:, 0]) - x0_old, -self.rate[0], self.rate[0])
            pr_new = pr_old + np.clip(self.pr_of(ac[:, 1]) - pr_old, -self.rate[1], self.rate[1])
            u_new = np.stack(self.u_of(x0_new, pr_new), axis=1)
        travel = 0.5 * np.abs(u_new - u_old).sum(axis=1)
        need = int(self.k[sel].max()) + 2
        if need > self.table.shape[1]:
            self._ensure_rows(need)
        kk = self.k[sel] + 1
        row = self.table[self._ar[sel], kk]
        # Commit the set-points only once the plant has advanced (IntegrationError: unchanged).
        x0_prev, pr_prev = self.x0[sel].copy(), self.pr[sel].copy()
        self.x0[sel], self.pr[sel] = x0_new, pr_new
        try:
            prm = self._params(sel, row)
            out = self._advance(sel, row, prm, u_new, travel, nclip)
        except BaseException:
            self.x0[sel], self.pr[sel] = x0_prev, pr_prev
            raise
        self.u[sel] = u_new
        return out

    def _advance(self, sel, row, prm, u, travel, nclip, warmup=False):
        cfg = self.cfg
        m = self.m
        inp = self.inp if isinstance(sel, slice) else self.inp[sel]
        inp[:, IN_OFF] = row[:, C_OFF]
        inp[:, IN_OFF_RATE] = row[:, C_OFF_RATE]
        inp[:, IN_AMP] = row[:, C_AMP]
        inp[:, IN_AMP_RATE] = row[:, C_AMP_RATE]
        full = isinstance(sel, slice)
        st = self.state if full else self.state.take(sel)
        t0 = st.t.copy()
        inp[:, IN_T_REF] = t0
        prev_phi = st.y[:, PHI].copy()
        samples = simulate(st, prm, inp, self.dt_star, m, rtol=cfg.rtol, atol=cfg.atol,
                           out=self.samples if full else None, num_threads=cfg.num_threads)
        if not full:
            self.state.y[sel], self.state.aux[sel], self.state.t[sel] = st.y, st.aux, st.t
            self.inp[sel] = inp
            self.samples[sel] = samples
        ts = t0[:, None] + self._offsets[None, :]
        ts[:, -1] = t0 + m * (self.dt_star / m)
        cmd = command_batch(ts, inp)
        self.cmd[sel] = cmd
        if self.sensors.enabled:
            angle = self.angle[sel]
            ids = self._ar[sel]
            read = self.sensors.measure(samples, prev_phi, angle, self.dt_star / m,
                                        [self.noise_rngs[b] for b in ids])
            self.angle[sel] = angle
            phi, p1, p2 = read[:, :, 0], read[:, :, 1], read[:, :, 2]
        else:
            phi, p1, p2 = samples[:, :, PHI], samples[:, :, 1], samples[:, :, 2]
        self.readings[sel, :, 0], self.readings[sel, :, 1], self.readings[sel, :, 2] = phi, p1, p2
        obs = self.obs if isinstance(sel, slice) else np.empty((len(sel), self.obs_dim),
                                                                np.float32)
        obs[:, 0:m] = (phi - PHI_CENTRE) / PHI_SCALE
        obs[:, m:2 * m] = (p1 - P_CENTRE) / P_SCALE
        obs[:, 2 * m:3 * m] = (p2 - P_CENTRE) / P_SCALE
        obs[:, 3 * m:4 * m] = (cmd - CMD_CENTRE) / CMD_SCALE
        obs[:, 4 * m] = u[:, 0]
        obs[:, 4 * m + 1] = u[:, 1]
        if cfg.observe_temperature:
            obs[:, 4 * m + 2] = (row[:, C_TEMP] - T_NOMINAL) / T_SCALE
        np.clip(obs, -OBS_BOUND, OBS_BOUND, out=obs)
        if not isinstance(sel, slice):
            self.obs[sel] = obs
        # Reward: one atlas lookup for all, at the true condition and the applied tuning.
        ab = self.lookup(prm[:, P_X0], prm[:, P_PR], row[:, C_VOFF], row[:, C_VAMP],
                         row[:, C_TL], row[:, C_TEMP])
        q = {"gain_advantage": ab[:, 0], "peak_margin": ab[:, 1],
             "margin": np.minimum(ab[:, 0], ab[:, 1])}
        if warmup:
            reward = np.zeros(len(ab))
        else:
            reward = self.reward_fn(q, travel)
            self.k[sel] += 1
            self.n_clipped[sel] += nclip
        k = self.k[sel].copy()
        terminated = np.zeros(len(ab), dtype=bool)
        if self.max_steps is None or warmup:
            truncated = np.zeros(len(ab), dtype=bool)
        else:
            truncated = k >= self.max_steps
        info = {
            "in_zone": q["margin"] >= 0.0,
            "gain_advantage_db": q["gain_advantage"],
            "peak_margin_db": q["peak_margin"],
            "zone_margin_db": q["margin"],
            "v_off": row[:, C_VOFF], "v_amp": row[:, C_VAMP], "t_l": row[:, C_TL],
            "temperature": row[:, C_TEMP],
            "x0": prm[:, P_X0].copy(), "p_r": self.pr[sel].copy(),
            "p_r_effective": prm[:, P_PR].copy(), "travel": travel, "action_clipped": nclip,
            "n_clipped": self.n_clipped[sel].copy(),
            "time": k * self.dt, "step": k,
        }
        return obs, reward, terminated, truncated, info


INFO_CONDITION = ("v_off", "v_amp", "t_l", "temperature")
INFO_TUNING = ("x0", "p_r", "p_r_effective")
INFO_FLAT = ("in_zone", "gain_advantage_db", "peak_margin_db", "zone_margin_db", "travel",
             "action_clipped", "n_clipped", "time", "step")


def info_dicts(info: dict) -> list[dict]:
    """Per-environment info dicts from the core's info arrays.

    Keys: ``in_zone``, ``gain_advantage_db``, ``peak_margin_db``,
    ``zone_margin_db``, ``travel``, ``action_clipped`` (components clipped this
    step), ``n_clipped`` (this episode), ``time`` (s), ``step``, and two dicts:
    ``condition`` (``v_off``, ``v_amp``, ``t_l``, ``temperature``) and ``tuning``
    (``x0``, ``p_r``, ``p_r_effective``).
    """
    cols = {k: np.asarray(v).tolist() for k, v in info.items()}
    n = len(cols["in_zone"])
    return [{**{k: cols[k][b] for k in INFO_FLAT},
             "condition": {k: cols[k][b] for k in INFO_CONDITION},
             "tuning": {k: cols[k][b] for k in INFO_TUNING}} for b in range(n)]


class ServoTuningEnv(gym.Env):
    """Online tuning of the new configuration of a rotary electrohydraulic servo.

    ## Description

    The plant is the "new configuration" of Leung (1989): a servovalve feeds one
    line to a hydraulic motor through a directional valve, the other chamber
    returns to tank through a metering orifice ``x0`` and a relief valve set to a
    back pressure ``p_r``.  It is driven open-loop by a command
    ``v_i(t) = v_off + v_amp s(t)`` (``s`` a zero-mean unit sine by default; square
    and two-step inputs as options) against a load torque ``t_l``, while a
    scenario (``scenario.py``) moves ``v_off``, ``v_amp`` and ``t_l`` by jumps and
    slow ramps and the oil temperature drifts, changing the plant's damping and
    leakage (``MODEL.md``, "Parameter drift").  The agent is the thesis's proposed
    on-line computer: every control interval it sets ``x0`` and ``p_r`` to keep
    the tuning in the operating zone -- steady-state gain at least, and
    resonance peak at most, the conventional configuration's for the same
    condition (thesis chapter 7).

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: ``a[0]`` the metering orifice,
    ``x0 = exp(log x0_min + (a[0] + 1)/2 (log x0_max - log x0_min))`` (default
    0.05-1.5, log-uniform); ``a[1]`` the relief setting,
    ``p_r = p_r_min + (a[1] + 1)/2 (p_r_max - p_r_min)`` (default 0-0.5).  Actions
    outside the box are clipped (counted in ``info``); a NaN or inf raises
    ``ValueError`` and changes nothing.  With ``rate_limits`` each set-point moves
    at most ``rate * control_interval`` per step towards its target.

    ## Observation Space

    ``Box(-10, 10, (4 m + 2 [+ 1],), float32)``, ``m = n_samples`` (default 16,
    so 66 elements), sampled at ``t_k + j dt/m``, ``j = 1..m``, within the last
    interval (``(value - centre) / scale``, about ``[-1, 1]`` in use):

    | index | element | centre, scale |
    |---|---|---|
    | ``0 .. m-1`` | speed ``phi = omega/omega_max`` (tachometer) | 0.25, 0.25 |
    | ``m .. 2m-1`` | chamber pressure ``p1 = P1/P_s`` | 0.5, 0.5 |
    | ``2m .. 3m-1`` | chamber pressure ``p2 = P2/P_s`` | 0.5, 0.5 |
    | ``3m .. 4m-1`` | the command ``v_i`` (the tuner knows its own) | 0.2, 0.25 |
    | ``4m`` | ``x0`` set-point applied, in action coordinates | 0, 1 |
    | ``4m+1`` | ``p_r`` set-point applied, in action coordinates | 0, 1 |
    | ``4m+2`` | oil temperature (only with ``observe_temperature``) | 45 degC, 15 |

    Speed and pressures pass through the sensor model (``sensors.py``: optional
    white noise and a tachometer ripple at seven times shaft speed); the
    set-points are the applied ones (after rate limits), not the sagged relief
    setting the plant sees.

    ## Rewards

    Default ``reward.ZoneMarginReward``:
    ``r = clip(min(G - G_c, P_c - P), -10, 3) - 0.1 travel`` (dB), the zone margin
    of the applied tuning for the true condition of the interval (input offset and
    amplitude, load, oil temperature, relief sag) minus a penalty on set-point
    travel ``(|du_x0| + |du_p_r|)/2``.  ``reward="gain_subject_to_peak"``:
    ``r = clip(G - G_c if P <= P_c else P_c - P, -10, 6) - 0.1 travel``.  ``G``,
    ``P`` are the sine-input steady-state gain and resonance peak over all
    frequencies (``zone.py``): a property of tuning and condition, not of the
    current input frequency or waveform.  They are interpolated from the zone atlas
    (``atlas.py``), whose error against direct computation is tested.

    ## Starting State

    Scenario drawn from the generator (default ``scenario.RandomScenarios``:
    ``v_off`` U(0.10, 0.30), ``v_amp`` U(0.05, 0.15) clamped to 0.25-0.70 ``v_off``, ``t_l``
    U(0, 0.232), oil 30-60 degC, sine with ``w*`` log-uniform 0.2-1.0 and a
    random phase).  Tuning uniform in the action box (``initial_tuning``).  The
    plant rests at the static equilibrium for ``v_off`` one interval before
    ``t = 0`` and runs through that interval, whose samples form the first
    observation.

    ## Episode End

    Truncation by the time limit, ``max_episode_steps`` (registered 200 steps =
    20 s of rig time = ``t*`` 2774).  There is no termination: the model has no
    physical failure mode within the action range (pressures stay between vacuum
    and about 2.3 ``P_s`` -- above supply when ``x0`` closes on the spinning motor,
    which then pumps its outlet -- and the speed below 0.5;
    ``tests/test_env_properties.py``), so ``terminated`` is always ``False``.  An
    integrator failure raises ``plant.IntegrationError`` (a defect, not an outcome)
    and leaves the state unchanged.

    ## Arguments

    ``gymnasium.make("ServoTuning-v0", render_mode=None, atlas=None, **options)``:
    ``render_mode`` ``None``, ``"rgb_array"`` or ``"human"``; ``atlas`` a path or
    ``Atlas`` (default the shipped one of the env's model: ``servo_env/data/atlas.npz``,
    or ``atlas_cavitation.npz`` with ``cavitation=True``); ``options`` the
    fields of :class:`EnvConfig`: ``control_interval`` (0.1 s), ``n_samples`` (16),
    ``horizon`` (200), ``scenarios`` ("random"), ``waveform``, ``frequency``,
    ``reward`` ("zone_margin"), ``x0_range`` ((0.05, 1.5)), ``p_r_range``
    ((0, 0.5)), ``rate_limits`` (None), ``sensors`` (None), ``relief_sag`` (0),
    ``dcv_delay`` (0), ``initial_tuning`` ("random"), ``observe_temperature``
    (False), ``cavitation`` (False: the thesis's equations, no pressure floor), ``rtol``,
    ``atol``, ``num_threads`` (1).  ``reset(seed=..., options={"scenario": s})``
    runs a given ``Scenario`` (or index of a fixed set); ``"initial_tuning"``
    overrides the start tuning.

    ## Version History

    * v0: initial version.  Since the ``cavitation`` option, the default plant is the
      thesis's equations (no pressure floor); the earlier default, both chambers
      floored at vacuum, is ``cavitation=True``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, atlas=None, **options):
        unknown = set(options) - set(EnvConfig.names())
        if unknown:
            raise ValueError(f"unknown argument(s) {sorted(unknown)}; valid: "
                             f"{['render_mode', 'atlas', *EnvConfig.names()]}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}; got {render_mode!r}")
        self.render_mode = render_mode
        self.config = EnvConfig(**options)
        self._core = TuningCore(1, self.config, atlas)
        self.observation_space = self._core.observation_space
        self.action_space = self._core.action_space
        self._history = None
        self._viewer = None
        self._all = np.zeros(1, dtype=np.int64)

    @property
    def atlas(self) -> Atlas:
        return self._core.atlas

    @property
    def scenario(self) -> Scenario | None:
        """The current episode's scenario."""
        return self._core.scenarios[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._core.rngs[0] = self.np_random
        obs, _, _, _, info = self._core.reset(self._all, options=options)
        info = info_dicts(info)[0]
        if self.render_mode is not None:
            from .render import EpisodeHistory

            self._history = EpisodeHistory(self._core.dt)
            self._record(info, None)
            if self.render_mode == "human":
                self.render()
        return obs[0].copy(), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self._core.step(action)
        info = info_dicts(info)[0]
        r = float(reward[0])
        if self.render_mode is not None:
            self._record(info, r)
            if self.render_mode == "human":
                self.render()
        return obs[0].copy(), r, bool(terminated[0]), bool(truncated[0]), info

    def _record(self, info, reward):
        c = self._core
        self._history.append(c.k[0], c.readings[0], c.cmd[0], info, reward)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode="
                            "'rgb_array' or 'human' to the constructor")
            return None
        from .render import HumanViewer, draw_episode

        img = draw_episode(self._history)
        if self.render_mode == "rgb_array":
            return img
        if self._viewer is None:
            self._viewer = HumanViewer()
        self._viewer.show(img)
        return None

    def close(self):
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
