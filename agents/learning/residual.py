"""Residual RL on top of the on-line computer: a policy that corrects ``zone-adaptive``.

:class:`ResidualTuning` wraps a ServoTuning vector env (SB3's VecEnv contract).  Each
step ``zone-adaptive`` (``agents.baselines.controllers.ZoneAdaptiveController``: the
torque balance's identification, then the atlas's best tuning at the identified
condition) proposes an action ``u_base``; the policy's action ``a`` in ``[-1, 1]^2``
corrects it, and the env receives

    u = clip(u_base + scale * a, -1, 1)

The policy sees what the identification knows: each observation is the env's,
followed by :data:`EXTRAS` values, ``u_base`` and the identified condition scaled to
about ``[-1, 1]``: ``(v_off - 0.2) / 0.1``, ``v_amp / 0.1``, ``(t_l - 0.1) / 0.1``,
``(T - 45) / 15``.  With the policy's mean action at zero (``train.py`` zeroes the
action layer of a new residual run) the wrapped env is ``zone-adaptive`` itself, so
learning starts at its level.

A run sets it with the hyperparameter ``residual: dict(scale=...)``
(``agents/hyperparams/ppo_residual.yml``); ``make_vec_env`` and
``LearnedPolicy.wrap`` put it innermost, so training, validation and ``evaluate.py``
see the same stack.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.baselines.controllers import ZoneAdaptiveController
from agents.baselines.receding import ZoneMPCController
from agents.runs.hyperparams import RESIDUAL_BASES, check_residual_scale
from servo_env.envs.interface import OBS_BOUND, T_SCALE
from servo_env.model.oil import T_NOMINAL

EXTRAS = 6  # u_base (2) and the identified v_off, v_amp, t_l, temperature


BASES = RESIDUAL_BASES


class ResidualTuning(VecEnvWrapper):
    """``zone-adaptive`` plus the policy's correction (module docstring).

    ``base``: ``"zone-adaptive"`` (the window identifier), ``"zone-adaptive-cd"``
    (the window dropped after a detected jump, ``RestartingIdentifier``) or
    ``"zone-mpc"`` (that identification, then the receding-horizon plan of
    ``agents.baselines.receding``).
    """

    def __init__(self, venv, scale: float = 0.25, base: str = "zone-adaptive"):
        self.scale = check_residual_scale(scale)
        if base not in BASES:
            raise ValueError(f"residual base must be one of {BASES}; got {base!r}")
        self.base = base
        self.ctrl = (
            ZoneMPCController(venv)
            if base == "zone-mpc"
            else ZoneAdaptiveController(venv, restart=base == "zone-adaptive-cd")
        )
        n = venv.observation_space.shape[0] + EXTRAS
        space = spaces.Box(-OBS_BOUND, OBS_BOUND, (n,), np.float32)
        super().__init__(venv, observation_space=space)
        self._base = np.zeros((venv.num_envs, 2))
        self._extra = np.zeros((venv.num_envs, EXTRAS))

    def _augment(self, obs, starts) -> np.ndarray:
        self._base, _ = self.ctrl.predict(obs, episode_start=starts)
        est = self.ctrl.last_estimate
        cond = np.stack(
            [
                (est["v_off"] - 0.2) / 0.1,
                est["v_amp"] / 0.1,
                (est["t_l"] - 0.1) / 0.1,
                (est["temperature"] - T_NOMINAL) / T_SCALE,
            ],
            axis=1,
        )
        self._extra = np.clip(np.concatenate([self._base, cond], axis=1), -OBS_BOUND, OBS_BOUND)
        return np.concatenate([obs, self._extra], axis=1).astype(np.float32)

    def reset(self):
        """Reset, and the base tuning of each env's first step."""
        obs = self.venv.reset()
        return self._augment(obs, np.ones(self.num_envs, dtype=bool))

    def correction(self, actions: np.ndarray) -> np.ndarray:
        """The policy action that makes the env apply ``actions`` from the current base.

        ``(actions - u_base) / scale``, clipped to the box (a teacher's absolute action
        becomes the residual the wrapper expects).
        """
        return np.clip((np.asarray(actions, float) - self._base) / self.scale, -1.0, 1.0)

    def step_async(self, actions) -> None:
        """Send ``clip(u_base + scale * actions, -1, 1)``."""
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
        self.venv.step_async(np.clip(self._base + self.scale * a, -1.0, 1.0))

    def step_wait(self):
        """Step; an env that finished restarts its identification on its new episode.

        Its ``terminal_observation`` (SB3 bootstraps a truncated episode's value from it)
        carries the extras its last action was chosen with: the identifier has already
        moved on to the new episode.
        """
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            term = infos[i].get("terminal_observation")
            if term is not None:
                infos[i]["terminal_observation"] = np.concatenate([term, self._extra[i]]).astype(
                    np.float32
                )
        return self._augment(obs, np.asarray(dones, dtype=bool)), rewards, dones, infos
