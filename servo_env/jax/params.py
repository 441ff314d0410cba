"""The twin's :class:`~servo_env.jax.state.EnvParams`, made on the host from a numba core.

Nothing here is re-expressed: the arrays are the numba ``TuningCore``'s own (its packed
plant row, action map, sensor model, reward parameters) and the atlas spline's
(``spline.JaxAtlasLookup.arrays``); a scenario's table is the one the numba core reads
(``envs.intervals.build_table``); the bank of scenarios is sampled by the config's own
generator.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from servo_env.envs.interface import NOMINAL_TUNING
from servo_env.envs.intervals import build_table
from servo_env.envs.reward import GainSubjectToPeakReward, ZoneMarginReward
from servo_env.envs.tuning_core import TuningCore
from servo_env.jax.spline import JaxAtlasLookup
from servo_env.jax.state import EnvParams
from servo_env.model.signals import CONST, KINDS
from servo_env.scenarios.generators import FixedScenarios
from servo_env.scenarios.scenario import Scenario


def scenario_bank(core: TuningCore, n: int, seed: int) -> list[Scenario]:
    """A fixed set's every scenario, else ``n`` drawn by the core's generator from ``seed``."""
    gen = core.generator
    if isinstance(gen, FixedScenarios):
        return [gen[i] for i in range(len(gen))]
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    cfg = core.cfg
    return [gen.sample(rng, cfg.horizon * core.dt, core.dt) for _ in range(n)]


def scenario_arrays(core: TuningCore, sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """``(table (H + 1, N_COL), wave (3,))`` of a scenario, as the numba core builds them.

    ``wave`` is the input's waveform code, ``w*`` and phase.  ``ValueError`` (the numba
    env's) if the atlas cannot score the scenario.
    """
    if not isinstance(sc, Scenario):
        raise ValueError(f"scenario must be None or a Scenario; got {sc!r}")
    core.require_scenario(sc, f"scenario {sc.name!r}")
    table = build_table(sc, core.cfg.horizon + 1, core.dt, core.base)
    kind = CONST if sc.waveform == "two_step" else KINDS[sc.waveform]
    return table, np.array([kind, sc.w, sc.phase], dtype=float)


def env_params(core: TuningCore, lookup: JaxAtlasLookup, bank: list[Scenario], dtype) -> EnvParams:
    """The :class:`EnvParams` of a core, its atlas lookup and scenario bank, in ``dtype``."""
    reward = core.reward_fn
    if not isinstance(reward, (ZoneMarginReward, GainSubjectToPeakReward)):
        raise ValueError(f"reward must be a shipped reward; got {type(reward).__name__}")
    cfg = core.cfg
    tables, waves = zip(*(scenario_arrays(core, sc) for sc in bank), strict=True)
    amap = core.actions
    lim = core.rate if core.rate is not None else (math.inf, math.inf)
    it = cfg.initial_tuning
    u_init = amap.coordinates(*(NOMINAL_TUNING if isinstance(it, str) else it))
    sens = core.sensors

    def a(v):
        return jnp.asarray(np.asarray(v, dtype=float), dtype=dtype)

    return EnvParams(
        prm=a(core.prm[0]),
        tables=a(np.stack(tables)),
        waves=a(np.stack(waves)),
        atlas=lookup.arrays(dtype),
        log_x0_range=a(amap.log_x0_range),
        p_r_range=a(amap.p_r_range),
        relief_sag=a(amap.relief_sag),
        step_limits=a(lim),
        rate_limited=jnp.asarray(core.rate is not None),
        noise_scale=a([sens.speed_noise, sens.pressure_noise, sens.pressure_noise]),
        ripple=a(sens.ripple),
        clip=a(reward.clip),
        travel_weight=a(reward.travel_weight),
        peak_weight=a(getattr(reward, "peak_weight", 1.0)),
        initial_u=a(np.clip(u_init, -1.0, 1.0)),
    )
