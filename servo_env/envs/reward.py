"""Reward functions of the tuning environment: swappable, batched components.

Contract: a reward is called once per step for all ``n`` environments,

    reward(q, travel) -> ndarray (n,)

with ``q`` a dict of arrays (dB) for each environment's *true* current condition
(input, load, oil temperature, sagged relief setting) and the tuning applied
during the step:

* ``q["gain_advantage"]`` ``A = G - G_c``: the new configuration's steady-state
  gain over the conventional configuration's, for the same condition;
* ``q["peak_margin"]`` ``B = P_c - P``: how far its resonance peak stays below the
  conventional one's;
* ``q["margin"]`` ``M = min(A, B)``: the zone margin, ``>= 0`` inside the
  operating zone (thesis chapter 7);

and ``travel`` the set-point travel of the step in action units,
``(|du_x0| + |du_p_r|) / 2`` in ``[0, 2]`` (``u`` the set-points in the ``[-1, 1]``
action coordinates, after clipping and rate limits).

The shipped rewards take numpy arrays or torch tensors alike (``differentiable``), so
a learner can optimise the env's own reward object.

``A`` and ``B`` are frequency-domain properties (gain and peak over all
frequencies, ``zone.py``) of the tuning and the condition, not of the input
waveform or frequency the plant is currently driven with: the reward scores the
tuning against the thesis's design criterion, whatever the tuner observes.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np

from servo_env.common.arrays import namespace


def _clip_pair(name: str, clip: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in clip)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a (low, high) pair with low < high; got {clip!r}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(
            f"{name} must be a (low, high) pair of finite numbers with low < high; got {clip!r}"
        )
    return lo, hi


def _weight(name: str, v: Any) -> float:
    scalar = bool(np.isscalar(v))  # not a TypeGuard: it would type v as str | bytes | ...
    if not (scalar and math.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be in [0, inf); got {v!r}")
    return float(v)


class RewardFunction(ABC):
    """Base class: see the module docstring for the call contract.

    ``differentiable``: whether ``__call__`` also takes torch tensors and is
    differentiable almost everywhere, so that a learner may optimise it directly (the
    imitation student's objective does; it refuses a reward that is not).
    """

    name: str = "reward"
    differentiable: bool = False

    @abstractmethod
    def __call__(self, q: Mapping[str, np.ndarray], travel: np.ndarray) -> np.ndarray:
        """Rewards ``(n,)`` from the atlas values ``q`` and the set-point ``travel``."""

    @property
    @abstractmethod
    def reward_range(self) -> tuple[float, float]:
        """Bounds of the reward."""


class ZoneMarginReward(RewardFunction):
    """Zone margin, clipped, minus a travel penalty (the default).

    ``r = clip(min(A, B), clip_low, clip_high) - travel_weight * travel``

    Defaults ``clip = (-10, 3)`` dB (far outside the zone ``A`` reaches -45 dB at
    the smallest ``x0``; the clip keeps returns on a scale of a few dB while still
    pointing towards the zone; inside it, margins of the rig's conditions are below
    about 1.5 dB, so the upper clip rarely binds) and ``travel_weight = 0.1`` dB per
    unit of travel (a full-range jump of both valves costs 0.2 dB; a step of 0.05
    costs 0.005 dB, below the margin differences that matter near the optimum).
    """

    name = "zone_margin"
    differentiable = True

    def __init__(
        self, clip: tuple[float, float] = (-10.0, 3.0), travel_weight: float = 0.1
    ) -> None:
        self.clip = _clip_pair("clip", clip)
        self.travel_weight = _weight("travel_weight", travel_weight)

    def __call__(self, q: Mapping[str, np.ndarray], travel: np.ndarray) -> np.ndarray:
        """``clip(min(A, B), *clip) - travel_weight * travel``, on numpy or torch arrays."""
        m = q["margin"]
        return namespace(m).clip(m, *self.clip) - self.travel_weight * travel

    @property
    def reward_range(self) -> tuple[float, float]:
        """``(clip_low - 2 travel_weight, clip_high)``: a step's travel is at most 2."""
        return (self.clip[0] - 2 * self.travel_weight, self.clip[1])


class GainSubjectToPeakReward(RewardFunction):
    """Gain advantage while the peak is not above the conventional one; peak excess otherwise.

    ``r = clip(A if B >= 0 else peak_weight * B, clip_low, clip_high) - travel_weight * travel``

    i.e. maximise the steady-state gain over the conventional configuration subject
    to ``P <= P_c``; a violated constraint pays ``peak_weight`` times the excess
    ``P - P_c`` (dB).  The reward jumps at ``B = 0`` (from ``A`` to about ``0``), as
    a constrained objective does.  Defaults ``clip = (-10, 6)`` dB,
    ``peak_weight = 1``, ``travel_weight = 0.1``.
    """

    name = "gain_subject_to_peak"
    differentiable = True

    def __init__(
        self,
        clip: tuple[float, float] = (-10.0, 6.0),
        peak_weight: float = 1.0,
        travel_weight: float = 0.1,
    ) -> None:
        self.clip = _clip_pair("clip", clip)
        self.peak_weight = _weight("peak_weight", peak_weight)
        self.travel_weight = _weight("travel_weight", travel_weight)

    def __call__(self, q: Mapping[str, np.ndarray], travel: np.ndarray) -> np.ndarray:
        """``clip(A if B >= 0 else peak_weight * B, *clip) - travel_weight * travel``."""
        a, b = q["gain_advantage"], q["peak_margin"]
        xp = namespace(a)
        raw = xp.where(b >= 0, a, self.peak_weight * b)
        return xp.clip(raw, *self.clip) - self.travel_weight * travel

    @property
    def reward_range(self) -> tuple[float, float]:
        """``(clip_low - 2 travel_weight, clip_high)``: a step's travel is at most 2."""
        return (self.clip[0] - 2 * self.travel_weight, self.clip[1])


REWARDS: dict[str, type[RewardFunction]] = {
    "zone_margin": ZoneMarginReward,
    "gain_subject_to_peak": GainSubjectToPeakReward,
}


def make_reward(spec: str | RewardFunction) -> RewardFunction:
    """A reward from a :class:`RewardFunction` or one of the names in ``REWARDS``."""
    if isinstance(spec, RewardFunction):
        return spec
    if isinstance(spec, str) and spec in REWARDS:
        return REWARDS[spec]()
    raise ValueError(f"reward must be one of {sorted(REWARDS)} or a RewardFunction; got {spec!r}")
