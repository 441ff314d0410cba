"""Options of servo_env/ServoTracking-v0: ServoTuning's, the loop, and the tracking reward."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from servo_env.common.checks import check_real
from servo_env.envs.config import EnvConfig
from servo_env.envs.tracking.reward import TRACKING_REWARDS
from servo_env.model.packing import EPS_MAX, EPS_MIN


@dataclass(frozen=True)
class TrackingConfig(EnvConfig):
    """Options of servo_env/ServoTracking-v0; invalid values raise ``ValueError``.

    Every option of ``envs.config.EnvConfig`` keeps its meaning, except:

    Attributes
    ----------
    eps : the velocity loop's ratio of maximum error voltage to maximum feedback
        voltage (eq. 5.6), in ``[0.05, 1000]``; default 1.0.  The loop is stable
        over the scenarios' speeds at 1 (at 0.5 it hunts below ``phi`` ~0.08).
    reward : ``"iae"`` (default) or ``"ise"`` (``tracking/reward.py``); the zone
        rewards do not apply (no atlas scores this env).
    error_scale : the reward's unit of error, in ``(0, 1]``; default 0.01.
    travel_weight : the reward's price of set-point travel, in ``[0, 10]``; default 0.1.
    waveform : the reference's shape, drawn per episode: default
        ``("square", "two_step", "sine")`` (steps, square waves and sines, on
        ramping and jumping offsets: ``generators.RandomScenarios``).
    frequency : the reference's ``w*``; default ``(0.1, 0.5)`` (periods of 13-63
        ``t*``, longer than the loop's settling time of ~5-7 ``t*``).
    circuit : ``"new"`` (default: the tuned configuration) or ``"conventional"`` (the
        servovalve circuit in the same loop: the baseline; the actions then move
        set-points that no valve of that circuit has).
    """

    eps: float = 1.0
    reward: str = "iae"  # the zone rewards do not apply
    error_scale: float = 0.01
    travel_weight: float = 0.1
    circuit: str = "new"
    waveform: str | Sequence[str] | None = ("square", "two_step", "sine")
    frequency: float | tuple[float, float] | None = (0.1, 0.5)

    def _check_reward(self) -> None:
        """The tracking options: ``reward``, ``eps``, ``error_scale``, ``travel_weight``."""
        if not isinstance(self.reward, str) or self.reward not in TRACKING_REWARDS:
            raise ValueError(
                f"reward must be one of {list(TRACKING_REWARDS)} for ServoTracking; "
                f"got {self.reward!r}"
            )
        check_real("eps", self.eps, EPS_MIN, EPS_MAX)
        check_real("error_scale", self.error_scale, 0.0, 1.0, lo_open=True)
        check_real("travel_weight", self.travel_weight, 0.0, 10.0)
        if self.circuit not in ("new", "conventional"):
            raise ValueError(f"circuit must be 'new' or 'conventional'; got {self.circuit!r}")
