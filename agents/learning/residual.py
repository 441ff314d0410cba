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

With ``corrects="condition"`` the policy corrects what the base *identified* instead of
what it sends: its action ``a`` in ``[-1, 1]^4`` moves the identified condition by
``scale * a * UNITS`` (the extras' units: 0.1 in ``v_off``, ``v_amp`` and ``t_l``, 15 degC
in ``T``), and the base tunes at the corrected condition (its ``tuning_at``: the
atlas's best tuning, or ``zone-mpc``'s plan).  A student of that kind learns what the
identification gets wrong, and the base keeps what it knows (the atlas, the rate
limits); at zero correction it is the base again.

A run sets it with the hyperparameter ``residual: dict(scale=...)``
(``agents/hyperparams/ppo_residual.yml``); ``make_vec_env`` and
``LearnedPolicy.wrap`` put it innermost, so training, validation and ``evaluate.py``
see the same stack.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper

from agents.common import registry
from agents.runs.hyperparams import (
    RESIDUAL_BASES,
    RESIDUAL_TARGETS,
    check_base_flags,
    check_residual_scale,
)
from servo_env.envs.interface import INFO_CONDITION, OBS_BOUND, T_SCALE
from servo_env.model.oil import T_NOMINAL

EXTRAS = 6  # u_base (2) and the identified v_off, v_amp, t_l, temperature
# The identified condition's scaling in the extras, (value - CENTRE) / UNITS; a condition
# correction moves it by scale * a * UNITS.
CENTRE = np.array([0.2, 0.0, 0.1, T_NOMINAL])
UNITS = np.array([0.1, 0.1, 0.1, T_SCALE])


BASES = RESIDUAL_BASES


class ResidualTuning(VecEnvWrapper):
    """``zone-adaptive`` plus the policy's correction (module docstring).

    ``base``: the registered tuner it corrects (``agents.common.registry``):
    ``"zone-adaptive"`` (the thesis's on-line computer) or ``"zone-mpc"`` (its
    identification restarting after a jump, the input from the command's sine fit, the
    load let ramp, then the receding-horizon plan of ``agents.baselines.receding``).
    ``input_fit`` / ``load_ramp``: may be named only as the base has them
    (``ValueError`` otherwise), as the configs of the runs trained with them do.
    """

    def __init__(
        self,
        venv,
        scale: float = 0.25,
        base: str = "zone-adaptive",
        corrects: str = "action",
        input_fit: bool | None = None,
        load_ramp: bool | None = None,
    ):
        self.scale = check_residual_scale(scale)
        if base not in BASES:
            raise ValueError(f"residual base must be one of {BASES}; got {base!r}")
        if corrects not in RESIDUAL_TARGETS:
            raise ValueError(
                f"residual corrects must be one of {RESIDUAL_TARGETS}; got {corrects!r}"
            )
        self.base = base
        self.corrects = corrects
        named = {"input_fit": input_fit, "load_ramp": load_ramp}
        check_base_flags(base, {k: v for k, v in named.items() if v is not None})
        self.ctrl = registry.make(base, venv)
        n = venv.observation_space.shape[0] + EXTRAS
        space = spaces.Box(-OBS_BOUND, OBS_BOUND, (n,), np.float32)
        dim = 4 if corrects == "condition" else 2
        acts = spaces.Box(-1.0, 1.0, (dim,), np.float32)
        super().__init__(venv, observation_space=space, action_space=acts)
        self._base = np.zeros((venv.num_envs, 2))
        self._cond = np.zeros((venv.num_envs, 4))
        self._extra = np.zeros((venv.num_envs, EXTRAS))

    def _augment(self, obs, starts) -> np.ndarray:
        self._base, _ = self.ctrl.predict(obs, episode_start=starts)
        est = self.ctrl.last_estimate
        self._cond = np.stack([np.asarray(est[k], float) for k in INFO_CONDITION], axis=1)
        cond = (self._cond - CENTRE) / UNITS
        self._extra = np.clip(np.concatenate([self._base, cond], axis=1), -OBS_BOUND, OBS_BOUND)
        return np.concatenate([obs, self._extra], axis=1).astype(np.float32)

    def reset(self):
        """Reset, and the base tuning of each env's first step."""
        obs = self.venv.reset()
        return self._augment(obs, np.ones(self.num_envs, dtype=bool))

    @property
    def proposal(self) -> np.ndarray:
        """What is corrected: ``u_base`` ``(n, 2)``, or the identified condition ``(n, 4)``."""
        return self._cond if self.corrects == "condition" else self._base

    def correction(self, target: np.ndarray) -> np.ndarray:
        """The policy action that turns the current proposal into ``target``.

        ``corrects="action"``: ``(actions - u_base) / scale``; ``"condition"``:
        ``(cond - cond_identified) / (scale UNITS)``; clipped to the box (a teacher's
        absolute action, or the true condition, becomes the residual the wrapper expects).
        """
        return self.residual(np.asarray(target, float), self.proposal)

    def residual(self, target: np.ndarray, proposal: np.ndarray) -> np.ndarray:
        """:meth:`correction` of ``target`` from a given ``proposal`` (recorded samples)."""
        unit = UNITS if self.corrects == "condition" else 1.0
        return np.clip((target - proposal) / (self.scale * unit), -1.0, 1.0)

    def step_async(self, actions) -> None:
        """Send ``clip(u_base + scale * actions, -1, 1)``, or the corrected condition's tuning.

        The base's ``tuning_at`` the corrected condition; ``u_base`` itself where the
        correction is zero.
        """
        if self.corrects == "action":
            a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
            self.venv.step_async(np.clip(self._base + self.scale * a, -1.0, 1.0))
            return
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 4)
        a = np.clip(a, -1.0, 1.0)
        out = self._base.copy()
        moved = np.flatnonzero((a != 0).any(axis=1))
        if len(moved):
            cond = self._cond + self.scale * a * UNITS
            cond[:, 1] = np.maximum(cond[:, 1], 0.0)  # an amplitude
            out[moved] = self.ctrl.tuning_at(cond)[moved]
        self.venv.step_async(out)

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
