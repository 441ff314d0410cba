"""Episodes of a tuner on the training distribution, as Minari episode buffers.

A batch of ``B`` episodes runs on one :class:`~servo_env.envs.sb3.ServoTuningVecEnv`
(random scenarios, the env's own training distribution), env ``i`` seeded
``seed + i``, for the env's ``horizon`` steps; the tuner is any policy of the benchmark
(``agents.benchmark.policy_specs.make_policy``), a learned one through its run's wrappers.
A :class:`RawRecorder` under those wrappers keeps what the env itself emitted:

* ``observations`` ``(T + 1, obs_dim)`` float32, the reset's first (the last is the
  terminal observation SB3 passes in the step's info);
* ``actions`` ``(T, 2)`` float32, as the policy gave them (the env clips and counts);
* ``rewards``, ``terminations`` (always False), ``truncations`` (True at step ``T``);
* ``infos`` ``(T + 1)`` per key: the true condition (``condition_v_off``, ``_v_amp``,
  ``_t_l``, ``_temperature``), the applied tuning (``tuning_x0``, ``_p_r``,
  ``_p_r_effective``), the zone's quantities (``zone_margin_db``, ``gain_advantage_db``,
  ``peak_margin_db``, ``in_zone``), ``travel``, ``action_clipped``, ``time``, ``step``.

The episode's ``seed`` is stored with it: ``gym.make(ENV_ID, **env_kwargs).reset(seed=s)``
followed by its actions replays it exactly (tested).  Minari's own ``DataCollector``
records one env step by step and needs jax for its list appends; episodes collected in
a batch go to Minari through ``EpisodeBuffer`` and ``create_dataset_from_buffers``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from minari.data_collector.episode_buffer import EpisodeBuffer
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.benchmark.policy_specs import make_policy, parse_spec
from servo_env.envs.interface import INFO_CONDITION, INFO_TUNING
from servo_env.envs.sb3 import ServoTuningVecEnv

INFO_SCALARS = (
    "zone_margin_db",
    "gain_advantage_db",
    "peak_margin_db",
    "in_zone",
    "travel",
    "action_clipped",
    "time",
    "step",
)
INFO_GROUPS = {
    "condition": INFO_CONDITION,
    "tuning": INFO_TUNING,
}


class RawRecorder(VecEnvWrapper):
    """Keeps the raw env's observations, rewards and infos of every step it passes on."""

    def __init__(self, venv: ServoTuningVecEnv):
        super().__init__(venv)
        self.raw = venv  # self.venv, typed as the raw env (its array observations, last_rewards)
        self.obs: list[np.ndarray] = []
        self.rewards: list[np.ndarray] = []
        self.infos: list[list[dict]] = []

    def reset(self):
        """Reset the env and start the records with its observations and reset infos."""
        obs = self.raw.reset()
        self.obs, self.rewards = [obs.copy()], []
        self.infos = [list(self.raw.reset_infos)]
        return obs

    def step_wait(self):
        """Step, recording the observation each env ended its step in (terminal or not)."""
        obs, rewards, dones, infos = self.raw.step_wait()
        ended = obs.copy()
        for b, info in enumerate(infos):
            if dones[b]:
                ended[b] = info["terminal_observation"]
        self.obs.append(ended)
        self.rewards.append(self.raw.last_rewards.copy())  # float64, as gym.make's env
        self.infos.append(infos)
        return obs, rewards, dones, infos


class RandomPolicy:
    """Uniform random actions in ``[-1, 1]^2`` from a seeded generator (the ``random`` tuner)."""

    def __init__(self, n: int, seed: int):
        self.n, self.rng = n, np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """``(actions (n, 2), None)``, as SB3's ``predict``."""
        return self.rng.uniform(-1.0, 1.0, (self.n, 2)).astype(np.float32), None


@dataclass
class Batch:
    """One batch of episodes, as Minari's buffers, and the seconds it took."""

    buffers: list[EpisodeBuffer]
    seconds: float


def _infos(steps: list[list[dict]], b: int) -> dict[str, list]:
    # Flat keys of Python scalars: Minari 0.5's arrow storage cannot read back 1-d numpy
    # arrays or nested dicts in infos (its decoder splits an empty shape string).
    out: dict[str, list] = {
        k: [s[b][k].item() if hasattr(s[b][k], "item") else s[b][k] for s in steps]
        for k in INFO_SCALARS
    }
    out["in_zone"] = [bool(v) for v in out["in_zone"]]
    for group, keys in INFO_GROUPS.items():
        for k in keys:
            out[f"{group}_{k}"] = [float(s[b][group][k]) for s in steps]
    return out


def collect_batch(policy: str, n: int, seed: int, env_kwargs: dict, *, first_id: int = 0) -> Batch:
    """``n`` episodes of ``policy`` (a benchmark spec or ``random``), envs seeded ``seed + i``."""
    import time

    t0 = time.perf_counter()
    venv = ServoTuningVecEnv(num_envs=n, **env_kwargs)
    horizon = venv.config.horizon
    rec = RawRecorder(venv)
    if policy == "random":
        pol, env = RandomPolicy(n, seed), rec
    else:
        pol = make_policy(parse_spec(policy), venv)
        wrap = getattr(pol, "wrap", None)
        env = wrap(rec) if wrap else rec
    venv.seed(seed)
    obs = env.reset()
    observe = getattr(pol, "observe_infos", None)
    if observe:
        observe(venv.reset_infos)
    actions = np.empty((horizon, n, 2), dtype=np.float32)
    starts, state = np.ones(n, dtype=bool), None
    for k in range(horizon):
        act, state = pol.predict(obs, state=state, episode_start=starts, deterministic=True)
        actions[k] = act
        obs, _, starts, infos = env.step(act)
        if observe:
            observe(infos)
    venv.close()
    o = np.stack(rec.obs, axis=1).astype(np.float32)  # (n, T + 1, obs_dim)
    r = np.stack(rec.rewards, axis=1)
    trunc = np.zeros(horizon, dtype=bool)
    trunc[-1] = True
    buffers = [
        EpisodeBuffer(
            id=first_id + b,
            seed=seed + b,
            observations=o[b],
            actions=actions[:, b],
            rewards=r[b].tolist(),
            terminations=[False] * horizon,
            truncations=trunc.tolist(),
            infos=_infos(rec.infos, b),
        )
        for b in range(n)
    ]
    return Batch(buffers, time.perf_counter() - t0)
