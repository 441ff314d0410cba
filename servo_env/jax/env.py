"""ServoTuning-v1 as pure JAX functions, in gymnax's convention.

:class:`ServoTuning` is the numba env's step (``envs/core.py``, ``envs/tuning_core.py``)
re-expressed as functions of ``(key, state, action, params)``: ``reset_env``,
``step_env`` (and gymnax's auto-resetting ``reset``/``step``), ``observation_space``,
``action_space``.  Everything the functions read is in :class:`EnvParams` (arrays) or
fixed on the env (shapes and switches: samples per interval, horizon, sensors on or
off, the reward's kind); everything they change is in :class:`EnvState`.  Both are
frozen dataclasses registered as pytrees with ``jax.tree_util.register_dataclass``
(``servo_env.jax.state``), so no dependency beyond JAX itself is needed (flax's
``struct.dataclass`` is the same registration; ``.replace`` is ``dataclasses.replace``).

What is reused rather than re-expressed: the config's validation, the atlas, its
lookup's clipping box, the reward's parameters, the action map's ranges, the sensor
model's figures and the plant's packed parameter row all come from a numba
``TuningCore`` made from the same options (``servo_env.jax.registration.make``), through
``servo_env.jax.params``; a scenario becomes the table the numba core reads
(``envs.intervals.build_table``) on the host.  Re-expressed
in JAX: the plant (``servo_env.jax.equations``, ``servo_env.jax.integrator``), the
equilibrium of a reset (``servo_env.jax.equilibrium``), the atlas's spline
(``servo_env.jax.spline``), and the few lines of the step itself below.

Scenarios: ``reset_env`` draws one from a bank of ``n_scenarios`` tables sampled once
by the config's own scenario generator (``scenario_seed``), or a fixed set's every
scenario; ``reset(key, params, scenario=s)`` starts the given ``Scenario``.

Randomness: a key gives the initial tuning, the shaft angle, the scenario and the
sensor noise.  The numba env draws its noise from numpy generators; to run the same
episode, :meth:`ServoTuning.start` and :meth:`ServoTuning.step_with_noise` take the
noise ``(m, 3)`` (standard normal, before scaling) as an argument, and
``tests/test_jax_twin.py`` passes the numba env's own draws.

A step whose integration fails (``integrator.IntegrationError`` in the numba env) ends
the episode here: ``done``, ``info["integration_failed"]``, the plant state unchanged.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from servo_env.envs.config import EnvConfig
from servo_env.envs.interface import (
    CMD_CENTRE,
    CMD_SCALE,
    OBS_BOUND,
    P_CENTRE,
    P_SCALE,
    PHI_CENTRE,
    PHI_SCALE,
    T_SCALE,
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
)
from servo_env.envs.reward import GainSubjectToPeakReward, ZoneMarginReward
from servo_env.envs.tuning_core import TuningCore
from servo_env.jax.equations import command
from servo_env.jax.equilibrium import equilibrium
from servo_env.jax.integrator import simulate
from servo_env.jax.params import env_params, scenario_arrays, scenario_bank
from servo_env.jax.spaces import Box
from servo_env.jax.spline import JaxAtlasLookup
from servo_env.jax.state import EnvParams, EnvState
from servo_env.model.integrator import FAIL_OK
from servo_env.model.oil import T_NOMINAL
from servo_env.model.packing import (
    A_ROUTE,
    N_AUX,
    P1,
    P2,
    P_CAVITATION,
    P_CEM,
    P_CIM,
    P_EPS_INV,
    P_GAMMA,
    P_PR,
    P_TL,
    P_X0,
    PHI,
    X_V,
)
from servo_env.model.sensors import SHAFT_RATE
from servo_env.scenarios.scenario import Scenario

ENV_ID = "servo_env/ServoTuning-v1"
N_SCENARIOS = 1024  # the bank reset_env draws from


class ServoTuning:
    """servo_env/ServoTuning-v1 in JAX (module docstring); made by :func:`make`.

    The shapes and switches of one config are fixed on the instance (methods are
    ``jit``-ted with the instance static, as gymnax's are).
    """

    def __init__(self, core: TuningCore, dtype, n_scenarios: int, scenario_seed: int):
        cfg = core.cfg
        if core.prm[0, P_EPS_INV] > 0.0:
            raise ValueError(
                "the JAX twin integrates the open-loop plant only; the atlas's model closes "
                "the velocity loop (eps)"
            )
        if core.spread is not None:
            raise ValueError(
                "the JAX twin runs the plant of the model: plant_spread must be None; got "
                f"{cfg.plant_spread!r}"
            )
        reward = core.reward_fn
        # the shipped classes exactly: a subclass may pay something else
        if not isinstance(reward, (ZoneMarginReward, GainSubjectToPeakReward)) or type(
            reward
        ) not in (ZoneMarginReward, GainSubjectToPeakReward):
            raise ValueError(
                "reward must be 'zone_margin' or 'gain_subject_to_peak' (their shipped "
                f"classes) for the JAX twin; got {type(reward).__name__}"
            )
        self.reward = reward
        self.config: EnvConfig = cfg
        self.dtype = jnp.dtype(dtype)
        self.core = core
        self.m = core.m
        self.horizon = cfg.horizon
        self.dt = float(core.dt)
        self.dt_star = float(core.dt_star)
        self.rtol, self.atol = float(cfg.rtol), float(cfg.atol)
        self.ripple_order = int(core.sensors.ripple_order)
        self.reward_kind = reward.name
        self.initial_tuning = cfg.initial_tuning
        self.observe_temperature = cfg.observe_temperature
        self.switching = cfg.dcv_delay > 0 or bool(core.prm[0, P_CAVITATION] > 0)
        self.obs_dim = core.obs_dim
        self.lookup = JaxAtlasLookup(core.lookup)
        self._bank = scenario_bank(core, n_scenarios, scenario_seed)
        self._params: EnvParams | None = None
        # What the traced functions depend on besides their arguments.  Envs that agree on
        # it share compiled code (jit keys its cache on the static env's hash): the ideal
        # and the realistic setting differ only in EnvParams (sensor figures, rate limits).
        self._static = (
            self.m,
            self.horizon,
            self.dt,
            self.dt_star,
            self.rtol,
            self.atol,
            self.ripple_order,
            self.reward_kind,
            self.initial_tuning == "random",
            self.observe_temperature,
            self.switching,
            self.obs_dim,
            self.dtype,
            self.lookup.degrees,
            self.lookup.ref_degrees,
        )

    def __hash__(self) -> int:
        """The hash of the static configuration (what the traced functions close over)."""
        return hash(self._static)

    def __eq__(self, other: object) -> bool:
        """Equal static configurations trace to the same functions."""
        return isinstance(other, ServoTuning) and self._static == other._static

    # ------------------------------------------------------------------ set-up (host)
    def scenario_arrays(self, sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
        """``(table (H + 1, N_COL), wave (3,))`` of a scenario (``params.scenario_arrays``)."""
        return scenario_arrays(self.core, sc)

    def default_params(self) -> EnvParams:
        """The :class:`EnvParams` of the config (``make`` returns them), made once."""
        if self._params is None:
            self._params = env_params(self.core, self.lookup, self._bank, self.dtype)
        return self._params

    # ------------------------------------------------------------------ spaces
    def observation_space(self, params: EnvParams | None = None) -> Box:
        """``[-OBS_BOUND, OBS_BOUND]^(4 m + 2 (+ 1))`` in the env's dtype."""
        return Box(-OBS_BOUND, OBS_BOUND, (self.obs_dim,), self.dtype)

    def action_space(self, params: EnvParams | None = None) -> Box:
        """``[-1, 1]^2``: the coordinates of ``(x0, p_r)`` (``envs.interface.ActionMap``)."""
        return Box(-1.0, 1.0, (2,), self.dtype)

    @property
    def name(self) -> str:
        """The environment id."""
        return ENV_ID

    @property
    def num_actions(self) -> int:
        """Dimensions of the action."""
        return 2

    # ------------------------------------------------------------------ the action map
    def _x0(self, u, p):
        lo, hi = p.log_x0_range[0], p.log_x0_range[1]
        return jnp.exp(lo + 0.5 * (u + 1.0) * (hi - lo))

    def _p_r(self, u, p):
        lo, hi = p.p_r_range[0], p.p_r_range[1]
        return lo + 0.5 * (u + 1.0) * (hi - lo)

    def _coordinates(self, x0, pr, p):
        lo, hi = p.log_x0_range[0], p.log_x0_range[1]
        ux = 2.0 * (jnp.log(x0) - lo) / (hi - lo) - 1.0
        up = 2.0 * (pr - p.p_r_range[0]) / (p.p_r_range[1] - p.p_r_range[0]) - 1.0
        return jnp.stack([ux, up])

    def _prm_row(self, row, x0, pr, p):
        sag = jnp.where(row[C_VAMP] > 0.0, 1.0 - p.relief_sag, 1.0)
        return (
            p.prm.at[P_GAMMA]
            .set(row[C_GAMMA])
            .at[P_CIM]
            .set(row[C_CIM])
            .at[P_CEM]
            .set(row[C_CEM])
            .at[P_TL]
            .set(row[C_TL])
            .at[P_X0]
            .set(x0)
            .at[P_PR]
            .set(pr * sag)
        )

    # ------------------------------------------------------------------ one interval
    def _interval(self, state: EnvState, row, prm, noise, p: EnvParams, enabled=True):
        """The plant over one interval, its readings and observation (``EnvCore._compute``).

        ``enabled`` false: no integration step is taken (the result is not used).
        """
        m, dts = self.m, self.dt_star
        wave = state.wave
        inp = jnp.stack(
            [
                wave[0],
                row[C_OFF],
                row[C_AMP],
                wave[1],
                wave[2],
                row[C_OFF_RATE],
                row[C_AMP_RATE],
                state.t,
            ]
        )
        y, aux, samples, code, _, _ = simulate(
            state.y,
            state.aux,
            state.t,
            dts,
            m,
            prm,
            inp,
            rtol=self.rtol,
            atol=self.atol,
            switching=self.switching,
            enabled=enabled,
        )
        offsets = jnp.arange(1, m + 1, dtype=self.dtype) * (dts / m)
        ts = (state.t + offsets).at[-1].set(state.t + m * (dts / m))
        cmd = jax.vmap(command, in_axes=(0, None))(ts, inp)
        readings = samples[:, jnp.array([PHI, P1, P2])]
        # The sensors' figures are EnvParams, so that one compiled step serves the ideal
        # and the rig's sensors; with ripple 0 and noise 0 the readings are the samples,
        # bit for bit (x * 1.0, x + 0.0), and the angle stands, as in SensorModel.measure.
        both = jnp.concatenate([state.y[PHI][None], samples[:, PHI]])
        inc = 0.5 * (both[1:] + both[:-1]) * (SHAFT_RATE * (dts / m))
        theta = state.angle + jnp.cumsum(inc)
        angle = jnp.where(p.ripple > 0, jnp.mod(theta[-1], 2 * np.pi), state.angle)
        readings = readings.at[:, 0].multiply(1.0 + p.ripple * jnp.sin(self.ripple_order * theta))
        readings = readings + noise * p.noise_scale
        return y, aux, code, angle, self._encode(readings, cmd, row[C_TEMP], state, p)

    def _encode(self, readings, cmd, temperature, state, p):
        parts = [
            (readings[:, 0] - PHI_CENTRE) / PHI_SCALE,
            (readings[:, 1] - P_CENTRE) / P_SCALE,
            (readings[:, 2] - P_CENTRE) / P_SCALE,
            (cmd - CMD_CENTRE) / CMD_SCALE,
            state.u,
        ]
        if self.observe_temperature:
            parts.append(((temperature - T_NOMINAL) / T_SCALE)[None])
        return jnp.clip(jnp.concatenate(parts), -OBS_BOUND, OBS_BOUND)

    def _margins(self, prm, row, p):
        a, b = self.lookup(
            p.atlas, prm[P_X0], prm[P_PR], row[C_VOFF], row[C_VAMP], row[C_TL], row[C_TEMP]
        )
        return a, b, jnp.minimum(a, b)

    # ------------------------------------------------------------------ reset
    @partial(jax.jit, static_argnums=(0,))
    def start(self, table, wave, u0, angle, noise, params: EnvParams, enabled=True):
        """A new episode of scenario ``(table, wave)`` from set-points ``u0`` and ``angle``.

        ``EnvCore.prepare_reset`` with every random draw given: the plant at rest at
        the warm-up's command, then the warm-up interval.  Returns ``(obs, state)``.
        ``enabled`` (a traced bool) false skips the equilibrium's and the interval's
        loops, and the result is meaningless: the auto-resetting :meth:`step` starts an
        episode only where one ended, so that a ``vmap``-ped batch whose episodes run on
        pays for none of them.
        """
        p = params
        table, wave = jnp.asarray(table, self.dtype), jnp.asarray(wave, self.dtype)
        noise = jnp.asarray(noise, self.dtype)
        u0 = jnp.clip(jnp.asarray(u0, self.dtype), -1.0, 1.0)
        x0, pr = self._x0(u0[0], p), self._p_r(u0[1], p)
        row = table[0]
        prm = self._prm_row(row, x0, pr, p)
        y0 = equilibrium(prm, row[C_OFF], enabled=enabled)
        aux = jnp.zeros(N_AUX, self.dtype).at[A_ROUTE].set(jnp.where(y0[X_V] >= 0, 1.0, -1.0))
        state = EnvState(
            y=y0,
            aux=aux,
            t=jnp.asarray(-self.dt_star, self.dtype),
            k=jnp.zeros((), jnp.int32),
            u=u0,
            x0=x0,
            p_r=pr,
            angle=jnp.asarray(angle, self.dtype),
            n_clipped=jnp.zeros((), jnp.int32),
            table=table,
            wave=wave,
        )
        y, aux, _, angle, obs = self._interval(state, row, prm, noise, p, enabled)
        return obs, replace(state, y=y, aux=aux, t=state.t + self.dt_star, angle=angle)

    def _draws(self, key, p: EnvParams):
        k_u, k_a, k_n = jax.random.split(key, 3)
        if self.initial_tuning == "random":
            u0 = jax.random.uniform(k_u, (2,), self.dtype, -1.0, 1.0)
        else:
            u0 = p.initial_u
        angle = jax.random.uniform(k_a, (), self.dtype, 0.0, 2 * np.pi)
        return u0, angle, self._noise(k_n)

    def _noise(self, key):
        return jax.random.normal(key, (self.m, 3), self.dtype)

    @partial(jax.jit, static_argnums=(0,))
    def reset_env(self, key: jax.Array, params: EnvParams):
        """A new episode of a scenario drawn from the bank: ``(obs, state)``."""
        return self._reset_where(key, params, True)

    def _reset_where(self, key, params: EnvParams, enabled):
        k_s, k_d = jax.random.split(key)
        i = jax.random.randint(k_s, (), 0, params.tables.shape[0])
        draws = self._draws(k_d, params)
        return self.start(params.tables[i], params.waves[i], *draws, params, enabled)

    @partial(jax.jit, static_argnums=(0,))
    def _reset_to(self, key, params, table, wave):
        return self.start(table, wave, *self._draws(key, params), params)

    def reset(self, key: jax.Array, params: EnvParams | None = None, scenario=None):
        """``(obs, state)``: ``reset_env``, or scenario ``scenario`` (a ``Scenario``) if given.

        ``scenario`` is the one the numba env takes as ``reset(options={"scenario": s})``;
        its table is built on the host, so this call is not itself traceable with one.
        """
        params = self.default_params() if params is None else params
        if scenario is None:
            return self.reset_env(key, params)
        table, wave = self.scenario_arrays(scenario)
        return self._reset_to(key, params, jnp.asarray(table, self.dtype), jnp.asarray(wave))

    # ------------------------------------------------------------------ step
    @partial(jax.jit, static_argnums=(0,))
    def step_with_noise(self, state: EnvState, action, noise, params: EnvParams):
        """One interval with the sensor noise ``noise`` ``(m, 3)`` given (module docstring).

        ``EnvCore.prepare_step`` for one environment: returns ``(obs, state, reward,
        done, info)``; ``done`` at the horizon or when the integration fails.
        """
        p = params
        noise = jnp.asarray(noise, self.dtype)
        a = jnp.asarray(action, self.dtype)
        ac = jnp.clip(a, -1.0, 1.0)
        nclip = jnp.sum(ac != a, dtype=jnp.int32)
        # ActionMap.reach: without limits the set-points are the action's own
        x0_a, pr_a = self._x0(ac[0], p), self._p_r(ac[1], p)
        lim = p.step_limits
        x0_l = state.x0 + jnp.clip(x0_a - state.x0, -lim[0], lim[0])
        pr_l = state.p_r + jnp.clip(pr_a - state.p_r, -lim[1], lim[1])
        limited = p.rate_limited
        x0 = jnp.where(limited, x0_l, x0_a)
        pr = jnp.where(limited, pr_l, pr_a)
        u = jnp.where(limited, self._coordinates(x0_l, pr_l, p), ac)
        travel = 0.5 * jnp.sum(jnp.abs(u - state.u))
        k = state.k + 1
        row = state.table[jnp.minimum(k, state.table.shape[0] - 1)]
        prm = self._prm_row(row, x0, pr, p)
        moved = replace(state, k=k, u=u, x0=x0, p_r=pr, n_clipped=state.n_clipped + nclip)
        y, aux, code, angle, obs = self._interval(moved, row, prm, noise, p)
        ga, pm, margin = self._margins(prm, row, p)
        if self.reward_kind == "zone_margin":
            raw = margin
        else:
            raw = jnp.where(pm >= 0, ga, p.peak_weight * pm)
        reward = jnp.clip(raw, p.clip[0], p.clip[1]) - p.travel_weight * travel
        failed = code != FAIL_OK
        new = replace(moved, y=y, aux=aux, t=state.t + self.dt_star, angle=angle)
        truncated = k >= self.horizon
        info: dict[str, Any] = {
            "in_zone": margin >= 0.0,
            "gain_advantage_db": ga,
            "peak_margin_db": pm,
            "zone_margin_db": margin,
            "v_off": row[C_VOFF],
            "v_amp": row[C_VAMP],
            "t_l": row[C_TL],
            "temperature": row[C_TEMP],
            "x0": x0,
            "p_r": pr,
            "p_r_effective": prm[P_PR],
            "travel": travel,
            "action_clipped": nclip,
            "n_clipped": new.n_clipped,
            "time": k * self.dt,
            "step": k,
            "truncated": truncated,
            "integration_failed": failed,
            "discount": jnp.asarray(1.0, self.dtype),
        }
        return obs, new, reward, truncated | failed, info

    @partial(jax.jit, static_argnums=(0,))
    def step_env(self, key: jax.Array, state: EnvState, action, params: EnvParams):
        """One interval, its noise drawn from ``key``: ``(obs, state, reward, done, info)``."""
        return self.step_with_noise(state, action, self._noise(key), params)

    @partial(jax.jit, static_argnums=(0,))
    def step(self, key: jax.Array, state: EnvState, action, params: EnvParams):
        """Gymnax's auto-resetting step: ``step_env``, then ``reset_env`` where ``done``.

        ``info["final_obs"]`` is ``step_env``'s observation, the episode's last where
        ``done`` (Gymnasium's vector envs' name): a learner bootstraps a truncated
        episode's value from it, as SB3 does from ``terminal_observation``.
        """
        k_step, k_reset = jax.random.split(key)
        obs_s, st_s, reward, done, info = self.step_env(k_step, state, action, params)
        obs_r, st_r = self._reset_where(k_reset, params, done)
        st = jax.tree_util.tree_map(lambda r, s: jnp.where(done, r, s), st_r, st_s)
        return jnp.where(done, obs_r, obs_s), st, reward, done, {**info, "final_obs": obs_s}
