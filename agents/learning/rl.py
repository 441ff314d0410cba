"""RL tuning policies on servo_env/ServoTuning-v1 with Stable-Baselines3.

Training stack (``make_vec_env``), innermost first::

    ServoTuningVecEnv   the native batched env (one plant-core call per step)
    ServoMonitor        SB3's VecMonitor, whose ``info["episode"]`` also carries the episode's
                        domain metrics (``agents.common.metrics``), the benchmark's definitions
    VecFrameStack       the last ``frame_stack`` observations: the condition (input,
                        load, oil) is only partly visible in one 0.1 s interval
    VecNormalize        observation normalisation (rewards left in dB); outermost, as
                        SB3's off-policy replay buffer expects

Run folders are described in ``agents/runs/model_set.py``.  :class:`LearnedPolicy` evaluates a saved
model of any run on a raw env by wrapping it as the run was wrapped: SB3's own
``VecFrameStack`` and a ``VecNormalize`` holding the saved statistics
(``agents.runs.statistics``) with ``training=False`` and ``norm_reward=False``, in the
run's order (this project stacks then normalises; rl-zoo3 normalises then stacks).  The
model loads through ``agents.runs.model_zip``: nothing of the run folder is unpickled.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor

from agents.common.metrics import domain_metrics
from agents.common.paths import HYPERPARAMS
from agents.common.registry import ALGOS
from agents.learning.residual import ResidualTuning
from agents.runs import errors, hyperparams, model_set, model_zip
from agents.runs.statistics import NormStats, read_stats
from servo_env import ENV_ID, TRACKING_ID


def load_hyperparams(algo: str, path: str | Path | None = None, env_id: str = ENV_ID) -> dict:
    """The hyperparameters for ``env_id`` from an rl-zoo3-style YAML, raw.

    Default: the package's ``hyperparams/ALGO.yml``.  Raw: strings stay strings
    (``hyperparams.resolve``).
    """
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}; got {algo!r}")
    return hyperparams.read_hyperparams(Path(path) if path else HYPERPARAMS / f"{algo}.yml", env_id)


_STEP_KEYS = ("in_zone", "zone_margin_db", "gain_advantage_db", "peak_margin_db", "travel")


class ServoMonitor(VecMonitor):
    """``VecMonitor`` whose ``info["episode"]`` also holds :data:`DOMAIN_METRICS`.

    ``VecMonitor(info_keywords=...)`` copies only the last step's values, while the
    metrics are over the whole episode; SB3 keeps ``info["episode"]`` in
    ``model.ep_info_buffer``, where ``DomainMetricsCallback`` averages them per rollout.
    Each env's per-step values are kept until its episode ends, then
    :func:`domain_metrics` (the benchmark's definitions) summarises them.
    """

    def __init__(self, venv, **kwargs):
        super().__init__(venv, **kwargs)
        self._zero()

    def _zero(self):
        self._steps: list[list] = [[] for _ in range(self.num_envs)]

    def reset(self):
        """Reset the envs, forgetting every env's per-step values."""
        self._zero()
        return super().reset()

    def step_wait(self):
        """Step the envs; an ending episode's ``info["episode"]`` gains its domain metrics."""
        obs, rewards, dones, infos = super().step_wait()
        for i, info in enumerate(infos):
            self._steps[i].append([info[k] for k in _STEP_KEYS])
        for j in np.flatnonzero(dones):
            v = np.asarray(self._steps[j], dtype=float).T
            infos[j]["episode"].update({k: float(x) for k, x in domain_metrics(*v).items()})
            self._steps[j] = []
        return obs, rewards, dones, infos


def make_vec_env(
    n_envs: int,
    seed: int,
    *,
    frame_stack: int = 4,
    normalize: dict | None = None,
    env_kwargs: dict | None = None,
    training: bool = True,
    vecnormalize=None,
    fixed_scenarios: bool = False,
    reseed: bool = False,
    env_id: str = ENV_ID,
    residual: dict | None = None,
):
    """The training (or evaluation) stack of the module docstring.

    ``env_id``: ``ENV_ID`` (ServoTuning, monitored by :class:`ServoMonitor`) or
    ``TRACKING_ID`` (ServoTracking's SB3 VecEnv under SB3's plain ``VecMonitor``: its
    episode return is the tracking benchmark's metric).

    ``vecnormalize``: statistics to continue from, a ``vecnormalize.npz`` path or the
    ``NormStats`` ``model_set.check_set`` read; their ``norm_reward`` is kept when
    ``training`` and turned off otherwise.  ``fixed_scenarios``: reset env ``i`` onto
    scenario ``i`` of the env's fixed set at every ``reset()`` (:class:`FixedScenarioEval`,
    innermost so that SB3's ``sync_envs_normalization`` sees matching wrapper stacks);
    ``reseed``: the
    same seeds ``seed + i`` at every ``reset()``, the scenarios drawn (:class:`ReseedEval`).
    ``residual``: the options of :class:`agents.learning.residual.ResidualTuning`, which
    then wraps the env next (the policy corrects ``zone-adaptive``), or ``None``.
    """
    from stable_baselines3.common.vec_env import VecEnv, VecFrameStack, VecNormalize

    from servo_env.envs.sb3 import ServoTuningVecEnv
    from servo_env.envs.tracking.envs import ServoTrackingVecEnv

    if env_id not in (ENV_ID, TRACKING_ID):
        raise ValueError(f"env_id must be {ENV_ID!r} or {TRACKING_ID!r}; got {env_id!r}")
    cls = ServoTuningVecEnv if env_id == ENV_ID else ServoTrackingVecEnv
    venv: VecEnv = cls(num_envs=n_envs, **(env_kwargs or {}))
    venv.seed(seed)
    if fixed_scenarios:
        venv = FixedScenarioEval(venv, seed)
    elif reseed:
        venv = ReseedEval(venv, seed)
    if residual is not None:
        if env_id != ENV_ID:
            raise ValueError(f"residual applies to {ENV_ID!r} only; got {env_id!r}")
        venv = ResidualTuning(venv, **residual)
    venv = ServoMonitor(venv) if env_id == ENV_ID else VecMonitor(venv)
    if frame_stack > 1:
        venv = VecFrameStack(venv, frame_stack)
    if vecnormalize is not None:
        stats = vecnormalize if isinstance(vecnormalize, NormStats) else read_stats(vecnormalize)
        venv = stats.wrap(venv, training=training, norm_reward=None if training else False)
    elif normalize is not None:
        venv = VecNormalize(venv, training=training, **normalize)
    return venv


class ReseedEval(VecEnvWrapper):
    """Every ``reset()`` seeds env ``i`` with ``seed + i``: each evaluation runs the same episodes.

    SB3's ``evaluate_policy`` resets the env once and counts episodes per env;
    with ``n_eval_episodes`` equal to ``num_envs``, every evaluation runs env ``i``'s
    one episode, drawn from seed ``seed + i``.
    """

    def __init__(self, venv, seed: int):
        super().__init__(venv)
        self.eval_seed = seed

    def reset(self):
        """Seed ``seed + i`` and reset env ``i``."""
        self.venv.seed(self.eval_seed)
        return self.venv.reset()

    def step_wait(self):
        """Step the wrapped envs, unchanged."""
        return self.venv.step_wait()


class FixedScenarioEval(ReseedEval):
    """Every ``reset()`` puts env ``i`` on scenario ``i`` of the env's fixed set, seed ``seed + i``.

    With ``num_envs`` equal to the number of scenarios (``ReseedEval``'s rule).
    """

    def reset(self):
        """Seed ``seed + i`` and reset env ``i`` onto scenario ``i`` of the fixed set."""
        self.venv.seed(self.eval_seed)
        self.venv.set_options([{"scenario": i} for i in range(self.num_envs)])
        return self.venv.reset()


class LearnedPolicy:
    """A saved SB3 model of a run folder (any layout of ``agents.runs.folders``), as a policy.

    ``LearnedPolicy.load(path, algo)`` checks the run at once (``errors.RunError`` saying
    what is wrong).  ``wrap(venv)`` puts a raw ``ServoTuningVecEnv`` into the run's frame
    stack and normalisation; ``predict`` then takes the wrapper's observations.
    ``env_kwargs`` are the env options the run was trained with.
    """

    def __init__(self, model, checked: model_set.Checked, algo: str):
        self.model = model
        self.checked = checked
        self.algo = algo
        self.frame_stack = checked.info.resolved.frame_stack
        self.env_kwargs = dict(checked.info.resolved.env_kwargs)
        self.recurrent = "Recurrent" in type(model.policy).__name__
        ms = checked.ms
        # rl-zoo3 keeps one vecnormalize.pkl for its best and final models, rewritten at
        # the end: a best model older than the end runs with later statistics.
        self.caveat = (
            f"{ms.model.name}: rl-zoo3 keeps no statistics of its own for its best "
            f"model; using {ms.vecnormalize} (the last ones zoo saved)"
            if ms.layout == "zoo" and ms.kind == "best" and checked.vecnormalize is not None
            else None
        )

    @classmethod
    def load(cls, path, algo: str | None = None, env_id: str = ENV_ID) -> LearnedPolicy:
        """The model at ``path``, its run checked; ``algo`` defaults to the run's.

        A ``RunError`` if ``algo`` is not the run's, the run was trained on another env
        than ``env_id``, no algorithm is known, or the model does not load.
        """
        ms = model_set.model_set(path)
        checked = model_set.check_set(ms, need_replay_buffer=False)
        if checked.info.env_id != env_id:
            raise errors.RunError(
                f"{ms.model} was trained on {checked.info.env_id}, not {env_id} (its run's "
                "config.yml)"
            )
        trained = checked.info.algo
        if algo is not None and trained is not None and algo != trained:
            raise errors.RunError(
                f"{ms.model} was trained with {trained}, not {algo} (its run's "
                f"args.yml); name it {trained}:{path}"
            )
        algo = algo or trained
        if algo not in ALGOS:
            raise errors.RunError(
                f"{ms.model}: its run records no algorithm; give it as "
                f"ALGO:PATH with ALGO in {ALGOS}"
            )
        probe = _raw_env(checked, env_id)
        space = wrap_checked(checked, probe)
        model = model_zip.load_model(
            checked,
            algo_class(algo),
            observation_space=space.observation_space,
            action_space=space.action_space,
        )
        return cls(model, checked, algo)

    def wrap(self, venv):
        """``venv`` in the run's frame stack and ``VecNormalize``, in the run's order.

        The statistics are frozen and rewards left raw (:func:`wrap_checked`).
        """
        return wrap_checked(self.checked, venv)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """Actions for ``obs`` (deterministic by default) and the recurrent state or ``None``."""
        if self.recurrent:
            return self.model.predict(
                obs, state=state, episode_start=episode_start, deterministic=deterministic
            )
        act, _ = self.model.predict(obs, deterministic=deterministic)
        return act, None


def _raw_env(checked: model_set.Checked, env_id: str):
    """A one-env raw vector env of ``env_id`` in the run's env options (for its spaces)."""
    from servo_env.envs.sb3 import ServoTuningVecEnv
    from servo_env.envs.tracking.envs import ServoTrackingVecEnv

    cls = ServoTuningVecEnv if env_id == ENV_ID else ServoTrackingVecEnv
    try:
        return cls(num_envs=1, **checked.info.resolved.env_kwargs)
    except (TypeError, ValueError) as e:
        raise errors.RunError(f"{checked.ms.run}: config.yml's env_kwargs: {e}") from None


def wrap_checked(checked: model_set.Checked, venv):
    """``venv`` in the frame stack and ``VecNormalize`` of the run of ``checked``.

    In the run's order: this project stacks then normalises, rl-zoo3 normalises each
    frame then stacks (statistics of one frame's size).  The statistics are frozen and
    rewards left raw.  A residual run's :class:`ResidualTuning` goes innermost.
    """
    from stable_baselines3.common.vec_env import VecFrameStack

    stats = checked.vecnormalize
    residual = checked.info.resolved.residual
    if residual is not None:
        venv = ResidualTuning(venv, **residual)
    single = venv.observation_space.shape[-1]
    k = checked.info.resolved.frame_stack
    if stats is not None:
        if k > 1 and stats.dim == single:  # rl-zoo3's order: normalise each frame, then stack
            return VecFrameStack(stats.wrap(venv, training=False, norm_reward=False), k)
        if stats.dim != single * k:
            raise errors.RunError(
                f"{checked.ms.vecnormalize} normalises {stats.dim} values; the env gives "
                f"{single} per frame with frame_stack {k}"
            )
    if k > 1:
        venv = VecFrameStack(venv, k)
    if stats is not None:
        venv = stats.wrap(venv, training=False, norm_reward=False)
    return venv


def algo_class(algo: str):
    """The SB3 class of ``algo`` (``ppo``, ``sac``, ``recurrentppo``), else ``ValueError``."""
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
