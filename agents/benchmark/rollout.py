"""The benchmark's episodes: one vector env, every policy on the same seeded episodes.

:func:`make_eval_env` puts env ``i`` on scenario ``i``; :func:`run_policy` runs a policy
on it from a fresh reset (env ``i`` seeded ``EVAL_SEED + i``, :func:`episode_seeds`) and
records every step; :func:`episode_metrics` turns a record into per-episode metrics, and
:func:`conventional_metrics` gives the reference circuit's, which is not run.
"""

from __future__ import annotations

import numpy as np

from agents.common.metrics import domain_metrics
from servo_env.envs.interface import INFO_CONDITION, info_calibrations, info_conditions

EVAL_SEED = 2026


def make_eval_env(scenarios, horizon: int, env_kwargs: dict | None = None):
    """The vector env of the benchmark: env ``i`` runs scenario ``i`` for ``horizon`` steps."""
    from servo_env.envs.sb3 import ServoTuningVecEnv

    return ServoTuningVecEnv(
        num_envs=len(scenarios),
        max_episode_steps=horizon,
        scenarios=scenarios,
        **(env_kwargs or {}),
    )


def episode_seeds(episodes) -> np.ndarray:
    """The seeds of a set's episodes ``episodes`` (indices): ``EVAL_SEED + j`` for episode ``j``."""
    return EVAL_SEED + np.asarray(list(episodes), np.int64)


def run_policy(
    policy,
    venv,
    horizon: int,
    desc: str | None = None,
    episodes: int | None = None,
    seeds=None,
) -> dict:
    """Run ``policy`` on ``venv`` (``make_eval_env``) for ``horizon`` steps from a fresh reset.

    Per-step arrays ``(n, horizon)``.  A learned policy steps ``venv`` through its run's
    wrappers (``LearnedPolicy.wrap``); the records come from the raw env beneath.
    ``desc``: label of a progress bar over the steps (None: no bar).  ``episodes``: the
    number of distinct episodes when ``venv`` holds several blocks of them (a
    :class:`~agents.benchmark.seed_batch.SeedBatch`), or ``seeds``: the distinct
    episodes' seeds (default ``EVAL_SEED + j`` for episode ``j``; :func:`episode_seeds`
    for a sample of a set's episodes), their number the episodes'.  Env ``i`` is seeded
    ``seeds[i % episodes]``.
    """
    from tqdm.auto import tqdm

    n = venv.num_envs
    wrap = getattr(policy, "wrap", None)
    env = wrap(venv) if wrap else venv
    seeds = episode_seeds(range(episodes or n)) if seeds is None else np.asarray(seeds)
    venv.seed([int(seeds[i % len(seeds)]) for i in range(n)])
    venv.set_options([{"scenario": i} for i in range(n)])
    obs = env.reset()
    observe = getattr(policy, "observe_infos", None)
    if observe:
        observe(venv.reset_infos)
    keys = (
        "reward",
        "in_zone",
        "zone_margin_db",
        "gain_advantage_db",
        "peak_margin_db",
        "travel",
        "x0",
        "p_r",
        "v_off",
        "v_amp",
        "t_l",
        "temperature",
        "est_v_off",
        "est_v_amp",
        "est_t_l",
        "est_temperature",
    )
    rec = {k: np.full((n, horizon), np.nan) for k in keys}
    rec["phi"] = np.zeros((n, horizon, venv.config.n_samples))
    rec["cmd"] = np.zeros((n, horizon, venv.config.n_samples))
    starts = np.ones(n, dtype=bool)
    state = None
    for k in tqdm(range(horizon), desc=desc, leave=False, disable=desc is None):
        act, state = policy.predict(obs, state=state, episode_start=starts, deterministic=True)
        est = getattr(policy, "last_estimate", None)
        obs, reward, dones, infos = env.step(act)
        starts = dones
        rec["reward"][:, k] = reward
        for name in ("in_zone", "zone_margin_db", "gain_advantage_db", "peak_margin_db", "travel"):
            rec[name][:, k] = [i[name] for i in infos]
        for name in ("x0", "p_r"):
            rec[name][:, k] = [i["tuning"][name] for i in infos]
        cond = info_conditions(infos)
        for j, name in enumerate(INFO_CONDITION):
            rec[name][:, k] = cond[:, j]
        if est is not None and "t_l" in est and not getattr(policy, "oracle", False):
            for name in INFO_CONDITION:
                if name in est:
                    rec[f"est_{name}"][:, k] = est[name]
        calib = info_calibrations(infos)
        if calib is not None:  # a plant spread: the valves' factors, and any estimate
            for j, name in enumerate(("k_x", "k_p")):
                rec.setdefault(name, np.full((n, horizon), np.nan))[:, k] = calib[:, j]
                if est is not None and name in est:
                    rec.setdefault(f"est_{name}", np.full((n, horizon), np.nan))[:, k] = est[name]
        core = venv.core
        rec["phi"][:, k] = core.readings[:, :, 0]
        rec["cmd"][:, k] = core.cmd
        if observe:
            observe(infos)
    return rec


def episode_metrics(rec: dict) -> dict:
    """Per-episode metrics (arrays ``(n,)``)."""
    return {
        "episode_reward": rec["reward"].sum(axis=1),
        **domain_metrics(
            rec["in_zone"],
            rec["zone_margin_db"],
            rec["gain_advantage_db"],
            rec["peak_margin_db"],
            rec["travel"],
            axis=1,
        ),
    }


def conventional_metrics(n: int) -> dict:
    """The reference itself: on the zone's boundary by definition (``G = G_c``, ``P = P_c``)."""
    z = np.zeros(n)
    return {
        "episode_reward": z,
        "time_in_zone_pct": np.full(n, 100.0),
        "zone_margin_db": z,
        "gain_advantage_db": z,
        "peak_margin_db": z,
        "worst_peak_excess_db": z,
        "travel": z,
    }
