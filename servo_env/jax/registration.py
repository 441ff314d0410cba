"""``servo_env.jax.make``: ``(env, env_params)`` of an environment id, as gymnax's ``make``."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from servo_env.envs.config import EnvConfig
from servo_env.envs.tuning_core import TuningCore
from servo_env.jax.env import ENV_ID, N_SCENARIOS, ServoTuning
from servo_env.jax.state import EnvParams


def make(env_id: str = ENV_ID, **options: Any) -> tuple[ServoTuning, EnvParams]:
    """``(env, env_params)`` of ``env_id``, as ``gymnax.make`` returns them.

    ``options``: those of the numba env (``EnvConfig``'s, and ``atlas``), plus
    ``dtype`` (``"float64"``, the default, or ``"float32"``), ``n_scenarios`` (the bank
    ``reset_env`` draws from, default 1024; a fixed set is taken whole) and
    ``scenario_seed`` (the bank's seed, default 0).  float64 needs JAX's 64-bit mode,
    switched on by the caller (``jax.config.update("jax_enable_x64", True)`` or
    ``JAX_ENABLE_X64=1``): importing servo_env never changes JAX's global config, and
    ``make`` refuses float64 without it rather than compute silently in float32.
    """
    if env_id != ENV_ID:
        raise ValueError(f"env_id must be {ENV_ID!r}; got {env_id!r}")
    atlas = options.pop("atlas", None)
    dtype = options.pop("dtype", "float64")
    n_scen = options.pop("n_scenarios", N_SCENARIOS)
    seed = options.pop("scenario_seed", 0)
    if dtype not in ("float64", "float32", jnp.float64, jnp.float32):
        raise ValueError(f"dtype must be 'float64' or 'float32'; got {dtype!r}")
    if jnp.dtype(dtype) == jnp.float64 and not jax.config.read("jax_enable_x64"):
        raise ValueError(
            "dtype='float64' needs JAX's 64-bit mode: call "
            "jax.config.update('jax_enable_x64', True) (or set JAX_ENABLE_X64=1) "
            "before make(), or pass dtype='float32'"
        )
    if not (isinstance(n_scen, int) and not isinstance(n_scen, bool) and 1 <= n_scen <= 1 << 16):
        raise ValueError(f"n_scenarios must be an int in [1, 65536]; got {n_scen!r}")
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"scenario_seed must be an int >= 0; got {seed!r}")
    unknown = set(options) - set(EnvConfig.names())
    if unknown:
        raise ValueError(
            f"unknown argument(s) {sorted(unknown)}; valid: "
            f"{['atlas', 'dtype', 'n_scenarios', 'scenario_seed', *EnvConfig.names()]}"
        )
    core = TuningCore(1, EnvConfig(**options), atlas)
    env = ServoTuning(core, dtype, n_scen, seed)
    return env, env.default_params()
