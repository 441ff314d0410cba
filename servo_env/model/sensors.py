"""Sensor models for the tuner's measurements of speed and pressures.

The tuner observes the motor speed ``phi`` (tachometer) and the chamber pressures
``p1``, ``p2`` (transducers) at the sample times of each control interval.  A
:class:`SensorModel` turns the plant's true samples into readings:

* **Tachometer ripple** (``docs/model.md``: the rig's tachometer showed a ripple at
  seven times the shaft speed): ``phi_m = phi (1 + ripple sin(order * theta))``,
  with ``theta`` the shaft angle.  The amplitude is proportional to the reading,
  as a commutator ripple is.  ``theta`` is accumulated from the samples by the
  trapezoid rule, ``dtheta/dt* = (omega_max/omega_h) phi``, from a random initial
  angle per episode; at the default 16 samples per 0.1 s the ripple is sampled far
  below its own frequency, so it aliases into broadband-looking error, as it would
  on a slowly sampled rig.
* **White noise**: ``+ N(0, speed_noise)`` on ``phi`` and ``+ N(0, pressure_noise)``
  on each pressure, independent per sample (units of ``omega_max`` and ``P_s``).

The thesis gives no figures for these; :meth:`SensorModel.rig` is a plausible
set (0.2 % of full speed and of supply pressure, 3 % ripple), and the default is
:meth:`SensorModel.ideal` (exact readings).  Noise only affects observations,
never the reward, which is computed from the true condition.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from servo_env.model.params import RigParams

_RIG = RigParams()
SHAFT_RATE = _RIG.omega_max / _RIG.omega_h  # rad of shaft per unit t* at phi = 1


@dataclass(frozen=True)
class SensorModel:
    """Measurement model (module docstring).  All fields ``>= 0``; ``ripple_order >= 1``."""

    speed_noise: float = 0.0
    pressure_noise: float = 0.0
    ripple: float = 0.0
    ripple_order: int = 7

    def __post_init__(self) -> None:
        """Validate the fields (``ValueError``)."""
        for name in ("speed_noise", "pressure_noise", "ripple"):
            v = getattr(self, name)
            # a plain bool, not np.isscalar's TypeGuard (whose union types v as str | bytes ...)
            scalar = bool(np.isscalar(v))
            if not (scalar and math.isfinite(v) and 0 <= v <= 1):
                raise ValueError(f"sensors.{name} must be in [0, 1]; got {v!r}")
        if not (isinstance(self.ripple_order, (int, np.integer)) and self.ripple_order >= 1):
            raise ValueError(
                f"sensors.ripple_order must be an integer >= 1; got {self.ripple_order!r}"
            )

    @classmethod
    def ideal(cls) -> SensorModel:
        """Exact readings."""
        return cls()

    @classmethod
    def rig(cls) -> SensorModel:
        """Plausible rig sensors: 0.2 % noise on speed and pressures, 3 % ripple at 7x."""
        return cls(speed_noise=0.002, pressure_noise=0.002, ripple=0.03)

    @property
    def noisy(self) -> bool:
        """Whether speed or pressure noise is on."""
        return self.speed_noise > 0 or self.pressure_noise > 0

    @property
    def enabled(self) -> bool:
        """Whether any sensor effect (noise or ripple) is on."""
        return self.noisy or self.ripple > 0

    def measure(
        self,
        samples: np.ndarray,
        prev_phi: np.ndarray,
        angle: np.ndarray,
        dt_sample: float,
        rngs: Sequence[np.random.Generator],
    ) -> np.ndarray:
        """Readings ``(n, m, 3)`` of ``phi, p1, p2`` from true ``samples`` ``(n, m, 4)``.

        ``prev_phi`` ``(n,)`` is the speed at the start of the interval, ``angle``
        ``(n,)`` the shaft angle there (updated in place to the interval's end);
        ``rngs`` one ``numpy.random.Generator`` per row (used only for white noise).
        """
        phi = samples[:, :, 3]
        out = samples[:, :, 1:4][:, :, [2, 0, 1]].copy()  # phi, p1, p2
        if self.ripple > 0:
            both = np.concatenate([prev_phi[:, None], phi], axis=1)
            inc = 0.5 * (both[:, 1:] + both[:, :-1]) * (SHAFT_RATE * dt_sample)
            theta = angle[:, None] + np.cumsum(inc, axis=1)
            angle[:] = np.mod(theta[:, -1], 2 * np.pi)
            out[:, :, 0] *= 1.0 + self.ripple * np.sin(self.ripple_order * theta)
        if self.noisy:
            m = phi.shape[1]
            scale = np.array([self.speed_noise, self.pressure_noise, self.pressure_noise])
            for b, rng in enumerate(rngs):
                out[b] += rng.standard_normal((m, 3)) * scale
        return out


def make_sensors(spec: str | dict[str, Any] | SensorModel | None) -> SensorModel:
    """``None``/``"ideal"``, ``"rig"``, a dict of fields or a :class:`SensorModel`."""
    if spec is None or spec == "ideal":
        return SensorModel.ideal()
    if spec == "rig":
        return SensorModel.rig()
    if isinstance(spec, SensorModel):
        return spec
    if isinstance(spec, dict):
        try:
            return SensorModel(**spec)
        except TypeError as e:
            raise ValueError(f"sensors: {e}") from None
    raise ValueError(f"sensors must be None, 'ideal', 'rig', a dict or a SensorModel; got {spec!r}")
