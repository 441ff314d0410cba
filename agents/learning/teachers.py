"""DAgger's teachers: what labels each visited observation (``agents.learning.imitation``).

A privileged :class:`OracleTeacher` reads the true condition from the infos; a
:class:`CausalTeacher` is a tuner that uses the observations and the model, run along
the rollout's path; a :class:`ConditionTeacher` labels with the true condition itself
(a condition-correcting residual student's target).  :func:`make_teacher` builds the
first two by name (:data:`TEACHERS`).
"""

from __future__ import annotations

import numpy as np

from agents.common import registry
from servo_env.envs.interface import info_conditions, interface_of


class _TunerTeacher:
    """A teacher that is a registered tuner (``agents.common.registry``) of :attr:`KINDS`."""

    KINDS: tuple[str, ...] = ()

    def __init__(self, base_env, kind: str):
        if kind not in self.KINDS:
            raise ValueError(f"teacher must be one of {self.KINDS}; got {kind!r}")
        self.kind = kind
        self.tuner = registry.make(kind, base_env)
        self.layout = interface_of(base_env).observations


class OracleTeacher(_TunerTeacher):
    """The privileged teacher's action for the condition each env is in.

    ``kind``: the registered tuner ``"zone-oracle"`` (the greedy oracle: the atlas's best
    tuning at the true condition) or ``"zone-oracle-mpc"`` (``agents.baselines.receding``:
    the receding-horizon plan at the true condition from the set-points applied now,
    which the rate limits make the better teacher).  Fed the infos directly.
    """

    KINDS = ("zone-oracle", "zone-oracle-mpc")

    def __init__(self, base_env, kind: str = "zone-oracle"):
        super().__init__(base_env, kind)

    def __call__(self, infos, frame=None, episode_start=None) -> np.ndarray:
        """The teacher's actions ``(n, 2)`` for the true conditions in ``infos``."""
        return self.tuner.oracle_actions(infos)


class CausalTeacher(_TunerTeacher):
    """A causal tuner's action, run along the trajectory the rollout visits.

    ``kind``: a registered tuner that uses no more than the observations and the model
    (``zone-mpc``, ``zone-adaptive``): its action is a function of what the env has
    returned, so a student that reads only the observations can learn it exactly.  The
    tuner is stateful (its identification's window), so it sees every step of every
    env, whoever acts: it is fed the env's newest raw observation and the episode
    starts, and is asked for its action each step.
    """

    KINDS = ("zone-mpc", "zone-adaptive")

    def __init__(self, base_env, kind: str = "zone-mpc"):
        super().__init__(base_env, kind)

    def __call__(self, infos, frame: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """The tuner's actions ``(n, 2)`` on the newest raw observation ``frame`` ``(n, f)``."""
        action, _ = self.tuner.predict(frame, episode_start=episode_start, deterministic=True)
        return np.asarray(action, np.float64)


TEACHERS = OracleTeacher.KINDS + CausalTeacher.KINDS


def make_teacher(base_env, kind: str):
    """The :class:`OracleTeacher` or :class:`CausalTeacher` named ``kind`` (:data:`TEACHERS`)."""
    for cls in (OracleTeacher, CausalTeacher):
        if kind in cls.KINDS:
            return cls(base_env, kind)
    raise ValueError(f"teacher must be one of {TEACHERS}; got {kind!r}")


class ConditionTeacher:
    """The true condition of the interval just run: a condition-correcting student's target.

    For a student under ``residual`` with ``corrects="condition"``.  The
    identification's estimate at a step is of that same interval, and
    ``zone-oracle-mpc`` plans at it.
    """

    kind = "condition"

    def __init__(self, base_env):
        self.layout = interface_of(base_env).observations

    def __call__(self, infos, frame=None, episode_start=None) -> np.ndarray:
        """``(v_off, v_amp, t_l, temperature)`` per env."""
        return info_conditions(infos)
