"""What a tuner of servo_env/ServoTracking-v0 knows: the shared interface and its reward."""

from __future__ import annotations

from dataclasses import dataclass

from servo_env.envs.interface import ControlInterface
from servo_env.envs.tracking.reward import TrackingReward


@dataclass(frozen=True)
class TrackingInterface(ControlInterface):
    """The :class:`~servo_env.envs.interface.ControlInterface` and the tracking reward.

    ``reward`` is ``r = -error(phi_ref - phi_meas) - w travel`` of the measured speed
    (``tracking.reward``); no atlas scores this env.
    """

    reward: TrackingReward
