"""The Gymnasium faces of servo_env/ServoTracking-v0: single env, Gymnasium and SB3 vector envs.

Each is its ServoTuning counterpart over :class:`~servo_env.envs.tracking.core.TrackingCore`
and :class:`~servo_env.envs.tracking.config.TrackingConfig`; the contract (spaces,
``reset(seed=...)``, truncation at ``horizon``, autoreset, validate-then-act,
determinism) is theirs.
"""

from __future__ import annotations

from typing import Any

from gymnasium.vector import AutoresetMode

from servo_env.envs.sb3 import ServoTuningVecEnv
from servo_env.envs.single import ServoTuningEnv
from servo_env.envs.tracking.config import TrackingConfig
from servo_env.envs.tracking.core import TrackingCore
from servo_env.envs.vector import ServoTuningVectorEnv


class ServoTrackingEnv(ServoTuningEnv):
    """servo_env/ServoTracking-v0: keep a closed-loop servo on its speed reference by tuning.

    The velocity loop (eq. 5.6, ``eps`` 1 by default) drives the new configuration
    from a reference ``v_i(t)``: steps, square waves and sines on offsets that jump
    and ramp, with the load and the oil drifting as in ServoTuning.  Each step the
    policy sets the metering orifice ``x0`` and the relief setting ``p_r`` (the same
    action map, rate limits and sag options); the observation is the same frame of
    sampled speed, pressures and command (the command is the reference) and the
    set-points.  The reward (``tracking/reward.py``) is the interval's integral error
    of the *measured* speed against the reference, minus a travel price: a quantity
    the rig's computer can log, so a tuner can be trained or checked on hardware.

    Options: those of ``TrackingConfig``.  No atlas; no render modes.
    """

    core_class = TrackingCore
    config_class = TrackingConfig
    metadata: dict[str, Any] = {"render_modes": [], "render_fps": 10}  # noqa: RUF012


class ServoTrackingVectorEnv(ServoTuningVectorEnv):
    """The native batched ``gymnasium.vector.VectorEnv`` of ServoTracking-v0."""

    core_class = TrackingCore
    config_class = TrackingConfig
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": [],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }


class ServoTrackingVecEnv(ServoTuningVecEnv):
    """ServoTracking-v0 as a Stable-Baselines3 ``VecEnv`` over one shared core."""

    core_class = TrackingCore
    config_class = TrackingConfig
