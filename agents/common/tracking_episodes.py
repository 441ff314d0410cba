"""Episodes of servo_env/ServoTracking-v0, run the same way for every tuner.

Seeds: the benchmark's test episodes are env seeds ``TEST_SEED0 + i``, validation
(a learned tuner's model selection, a tuned baseline's grid search) ``VAL_SEED0 + i``;
training draws its episodes from seeds ``1 + i`` (``agents.learning.tracking``).  The
three streams share no episode.

Two runners return the same per-episode record -- ``return`` (the sum of the
rewards), ``error`` and ``error_true`` (the episode's mean of ``info["tracking_error"]``
measured and of ``info["tracking_error_true"]``):

* :func:`run_tuner` for a tuner ``act(interface, obs, info) -> actions`` of the native
  Gymnasium vector env, on any list of seeds (a seed may repeat: a grid of tunings runs
  as one batch);
* :func:`run_policy` for a learned policy (``agents.learning.rl.LearnedPolicy``) in
  its run's wrappers around the SB3 VecEnv over the same core.  Env ``i`` of either
  draws its episode from seed ``seed0 + i`` (``tests/test_tracking_learned.py`` checks
  that both give one tuning the same episodes, bit for bit).
"""

from __future__ import annotations

import numpy as np

HORIZON = 200
TEST_SEED0 = 7_000_000
VAL_SEED0 = 6_000_000


def _record(ret, err, err_true) -> dict[str, np.ndarray]:
    return {"return": ret, "error": err / HORIZON, "error_true": err_true / HORIZON}


def run_tuner(act, seeds, env_kwargs: dict) -> dict[str, np.ndarray]:
    """Per-episode record of ``act`` on the episodes of env seeds ``seeds`` (one env each).

    A tuner with a ``reset(n)`` method is told first that ``n`` episodes start; one
    with an ``attach(core)`` method is handed the env's core (a clairvoyant yardstick
    previews steps through it).
    """
    from servo_env.envs.tracking.envs import ServoTrackingVectorEnv

    seeds = [int(s) for s in seeds]
    episodes = len(seeds)
    env = ServoTrackingVectorEnv(
        episodes, max_episode_steps=HORIZON, autoreset_mode="Disabled", **env_kwargs
    )
    if hasattr(act, "reset"):
        act.reset(episodes)
    if hasattr(act, "attach"):
        act.attach(env.core)
    obs, info = env.reset(seed=seeds)
    ret, err, err_true = np.zeros(episodes), np.zeros(episodes), np.zeros(episodes)
    trunc = np.zeros(episodes, bool)
    for _ in range(HORIZON):
        obs, r, _, trunc, info = env.step(act(env.interface, obs, info))
        ret += r
        err += info["tracking_error"]
        err_true += info["tracking_error_true"]
    if not trunc.all():
        raise RuntimeError("episodes did not end at the horizon")
    return _record(ret, err, err_true)


def run_policy(policy, seed0: int, episodes: int, env_kwargs: dict) -> dict[str, np.ndarray]:
    """Per-episode record of a ``LearnedPolicy`` (deterministic) on seeds ``seed0 + i``.

    ``env_kwargs`` are laid over the options the policy was trained with.
    """
    from servo_env.envs.tracking.envs import ServoTrackingVecEnv

    venv = ServoTrackingVecEnv(
        num_envs=episodes,
        max_episode_steps=HORIZON,
        **{**policy.env_kwargs, **env_kwargs},
    )
    venv.seed(seed0)
    wrapped = policy.wrap(venv)
    obs = wrapped.reset()
    ret, err, err_true = np.zeros(episodes), np.zeros(episodes), np.zeros(episodes)
    state, start = None, np.ones(episodes, bool)
    dones = np.zeros(episodes, bool)
    for _ in range(HORIZON):
        act, state = policy.predict(obs, state=state, episode_start=start)
        obs, r, dones, infos = wrapped.step(act)
        start = dones
        ret += r
        err += np.array([i["tracking_error"] for i in infos])
        err_true += np.array([i["tracking_error_true"] for i in infos])
    if not dones.all():
        raise RuntimeError("episodes did not end at the horizon")
    return _record(ret, err, err_true)
