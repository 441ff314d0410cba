"""RL tuning policies on ServoTuning-v0 with Stable-Baselines3.

Training stack (``make_vec_env``), innermost first::

    ServoTuningVecEnv   the native batched env (one plant-core call per step)
    VecMonitor          episode returns/lengths for logging (SB3 does not add it to a VecEnv)
    VecFrameStack       the last ``frame_stack`` observations: the condition (input,
                        load, oil) is only partly visible in one 0.1 s interval
    VecNormalize        observation normalisation (rewards left in dB); outermost, as
                        SB3's off-policy replay buffer expects

A run folder (rl-zoo3's layout) holds ``config.yml`` (the hyperparameters used),
``args.yml``, ``model.zip``, ``vecnormalize.pkl``, ``checkpoints/``,
``best/`` (EvalCallback on the validation scenarios) and ``tb/`` (TensorBoard).

:class:`SB3Policy` runs a saved model on *raw* env observations, redoing the
normalisation (from ``vecnormalize.pkl``) and the frame stacking (SB3's own
``StackedObservations``) itself, so that every policy -- learned or not --
goes through one evaluation loop on one env.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import yaml
from stable_baselines3.common.vec_env import VecEnvWrapper

from servo_env import ENV_ID

HYPERPARAMS = Path(__file__).with_name("hyperparams")
DATA = Path(__file__).with_name("data")
ALGOS = ("ppo", "sac", "recurrentppo")


def load_hyperparams(algo: str, path: str | Path | None = None, env_id: str = ENV_ID) -> dict:
    """The hyperparameters for ``env_id`` from an rl-zoo3-style YAML (``hyperparams/ALGO.yml``)."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}; got {algo!r}")
    path = Path(path) if path else HYPERPARAMS / f"{algo}.yml"
    doc = yaml.safe_load(path.read_text())
    if env_id not in doc:
        raise ValueError(f"{path} has no entry for {env_id}")
    return dict(doc[env_id])


def make_vec_env(n_envs: int, seed: int, *, frame_stack: int = 4, normalize: dict | None = None,
                 env_kwargs: dict | None = None, training: bool = True, vecnormalize=None,
                 fixed_scenarios: bool = False):
    """The training (or evaluation) stack of the module docstring.

    ``fixed_scenarios``: reset env ``i`` onto scenario ``i`` of the env's fixed set
    at every ``reset()`` (:class:`FixedScenarioEval`, placed innermost so that
    SB3's ``sync_envs_normalization`` sees matching wrapper stacks).
    """
    from stable_baselines3.common.vec_env import VecFrameStack, VecMonitor, VecNormalize

    from servo_env.sb3_vec_env import ServoTuningVecEnv

    venv = ServoTuningVecEnv(num_envs=n_envs, **(env_kwargs or {}))
    venv.seed(seed)
    if fixed_scenarios:
        venv = FixedScenarioEval(venv, seed)
    venv = VecMonitor(venv)
    if frame_stack > 1:
        venv = VecFrameStack(venv, frame_stack)
    if vecnormalize is not None:
        venv = VecNormalize.load(str(vecnormalize), venv)
        venv.training = training
        venv.norm_reward = False
    elif normalize is not None:
        venv = VecNormalize(venv, training=training, **normalize)
    return venv


class FixedScenarioEval(VecEnvWrapper):
    """Every ``reset()`` puts env ``i`` on scenario ``i`` of the env's fixed set, seed ``seed + i``.

    SB3's ``evaluate_policy`` resets the env once and counts episodes per env;
    with ``num_envs`` equal to the number of scenarios and ``n_eval_episodes``
    the same, every evaluation runs the same episodes.
    """

    def __init__(self, venv, seed: int):
        super().__init__(venv)
        self.eval_seed = seed

    def reset(self):
        self.venv.seed(self.eval_seed)
        self.venv.set_options([{"scenario": i} for i in range(self.num_envs)])
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()


class SB3Policy:
    """A saved SB3 model as a policy on raw ServoTuning-v0 observations (module docstring).

    ``SB3Policy.load("runs/NAME/model.zip")`` finds ``vecnormalize.pkl`` and
    ``config.yml`` beside the model.
    """

    def __init__(self, model, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8,
                 frame_stack: int = 1):
        self.model = model
        self.obs_rms = obs_rms
        self.clip_obs, self.epsilon = clip_obs, epsilon
        self.frame_stack = frame_stack
        self._stack = None
        self._space = None
        self._recurrent = hasattr(model, "policy") and "Recurrent" in type(model.policy).__name__

    @classmethod
    def load(cls, path) -> SB3Policy:
        path = Path(path)
        folder = path.parent
        cfg = yaml.safe_load((folder / "config.yml").read_text()) if (
            folder / "config.yml").exists() else {}
        algo = cfg.get("algo", "ppo")
        model = algo_class(algo).load(str(path), device="cpu")
        obs_rms, clip_obs, eps = None, 10.0, 1e-8
        vn = folder / "vecnormalize.pkl"
        if vn.exists():
            with open(vn, "rb") as f:
                norm = pickle.load(f)
            obs_rms, clip_obs, eps = norm.obs_rms, norm.clip_obs, norm.epsilon
        return cls(model, obs_rms, clip_obs, eps, int(cfg.get("frame_stack", 1)))

    def _normalise(self, obs):
        if self.obs_rms is None:
            return obs.astype(np.float32)
        z = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        from gymnasium import spaces
        from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        n = len(batch)
        starts = (np.ones(n, bool) if episode_start is None
                  else np.atleast_1d(np.asarray(episode_start, bool)))
        # Normalise then stack, or stack then normalise, as the statistics were kept.
        stack_first = (self.obs_rms is not None and self.frame_stack > 1
                       and np.shape(self.obs_rms.mean)[-1] == self.frame_stack * batch.shape[1])
        z = batch.astype(np.float32) if stack_first else self._normalise(batch)
        if self.frame_stack > 1:
            if self._stack is None or self._stack.stacked_obs.shape[0] != n:
                box = spaces.Box(-np.inf, np.inf, (batch.shape[1],), np.float32)
                self._stack = StackedObservations(n, self.frame_stack, box)
                z = self._stack.reset(z)
            else:
                # VecFrameStack's own update: an env whose episode just started is zeroed.
                z, _ = self._stack.update(z, starts, [{} for _ in range(n)])
                z = z.copy()
        if stack_first:
            z = self._normalise(z)
        if self._recurrent:
            act, state = self.model.predict(z, state=state, episode_start=starts,
                                            deterministic=deterministic)
        else:
            act, _ = self.model.predict(z, deterministic=deterministic)
        return (act[0] if single else act), state


def algo_class(algo: str):
    if algo == "ppo":
        from stable_baselines3 import PPO

        return PPO
    if algo == "sac":
        from stable_baselines3 import SAC

        return SAC
    if algo == "recurrentppo":
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO
    raise ValueError(f"algo must be one of {ALGOS}; got {algo!r}")
