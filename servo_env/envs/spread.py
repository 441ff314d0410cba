"""The plant spread: valves that are not their dials, drawn per episode (``plant_spread=``).

A rig's metering orifice and relief valve do not do exactly what their dials say, and
no tuner's model knows by how much.  With a spread, each episode draws two calibration
errors ``d = (d_x0, d_p_r)``, uniform in the spread's ranges, and the plant runs at

    x0_true  = clip(x0 (1 + d_x0), *VALVE_TRAVEL["x0"])
    p_r_true = clip(p_r s (1 + d_p_r), *VALVE_TRAVEL["p_r"])

for the set-points ``(x0, p_r)`` the tuner sent (``s`` the relief valve's sag factor,
``interface.ActionMap.sag_factor``).  The clip is the valves' travel: the shipped
atlas's grid, so that the reward, looked up at ``(x0_true, p_r_true)``, is the zone
margin of the plant that runs.  The two parameters are the ones the sensitivity study
measured to move the zone most (``analysis.sensitivity``: a 20 % error of the orifice
costs a tuner that trusts the model 0.25-0.37 dB of margin on average, the relief
valve's 0.27-0.29; the load's friction and inertia follow at under 0.1, the leakages
and the servovalve's time constant at under 0.01), and the identification of the
condition does not see them (the torque balance has no valve in it).

The draw comes from the episode's seed: a fourth child of the reset's ``SeedSequence``
(``core.EnvCore``: the scenario, the start and the sensor noise are the first three),
so an episode's plant depends on its seed alone, whatever the batch, and the other
three streams are those of the same seed without a spread.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from servo_env.common.checks import check_pair

# The valves' travel: the shipped atlas's grid of x0 and p_r.
VALVE_TRAVEL = {"x0": (0.05, 1.5), "p_r": (0.0, 0.5)}
D_MAX = 0.5  # a calibration error of more than half the dial is not a calibration


@dataclass(frozen=True)
class PlantSpread:
    """The ranges of the valves' calibration errors, fractions of the dial.

    ``x0_calibration``: ``(lo, hi)`` of ``d_x0``, default ``(-0.1, 0.1)``: the thesis
    reads its metering valve's five turns as ``x0`` 0.379 and as 0.397 (4.6 % apart,
    appendix I.1), and a needle valve's flow coefficient from a catalogue is no closer;
    ``p_r_calibration``: of ``d_p_r``, default ``(-0.06, 0.06)``: the size of the sag
    the thesis measured on its relief valve under an oscillating flow (about 6 %).
    Each within ``[-0.5, 0.5]``, ``lo <= hi``.
    """

    x0_calibration: tuple[float, float] = (-0.1, 0.1)
    p_r_calibration: tuple[float, float] = (-0.06, 0.06)

    def __post_init__(self) -> None:
        """Refuse a range outside ``[-D_MAX, D_MAX]`` or upside down; store float pairs."""
        for name in ("x0_calibration", "p_r_calibration"):
            lo, hi = check_pair(f"plant_spread.{name}", getattr(self, name))
            if not -D_MAX <= lo <= hi <= D_MAX:
                raise ValueError(
                    f"plant_spread.{name} must be a (lo, hi) pair with "
                    f"{-D_MAX:g} <= lo <= hi <= {D_MAX:g}; got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, (lo, hi))

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """One episode's calibration factors ``(1 + d_x0, 1 + d_p_r)``, uniform ``d``."""
        lo = np.array([self.x0_calibration[0], self.p_r_calibration[0]])
        hi = np.array([self.x0_calibration[1], self.p_r_calibration[1]])
        return 1.0 + rng.uniform(lo, hi)

    def as_dict(self) -> dict[str, list[float]]:
        """The ranges, JSON-ready."""
        return {
            "x0_calibration": list(self.x0_calibration),
            "p_r_calibration": list(self.p_r_calibration),
        }


def make_spread(spec: Any) -> PlantSpread | None:
    """The spread of an env's ``plant_spread`` option, or ``None``; ``ValueError`` if invalid.

    ``None``/``False`` (no spread), ``True``/``"rig"`` (the defaults), a dict of
    :class:`PlantSpread`'s fields or a ``PlantSpread``.
    """
    if spec is None or spec is False:
        return None
    if spec is True or spec == "rig":
        return PlantSpread()
    if isinstance(spec, PlantSpread):
        return spec
    if isinstance(spec, Mapping):
        bad = sorted(set(spec) - {"x0_calibration", "p_r_calibration"})
        if bad:
            raise ValueError(
                f"plant_spread's keys are x0_calibration and p_r_calibration; got {bad}"
            )
        return PlantSpread(**spec)
    raise ValueError(
        "plant_spread must be None, 'rig' (True), a dict of x0_calibration and "
        f"p_r_calibration (lo, hi) ranges or a PlantSpread; got {spec!r}"
    )


def openings(
    x0: np.ndarray, p_r_eff: np.ndarray, calibration: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """What the valves open at: ``(x0_true, p_r_true)`` of the module docstring.

    ``x0`` and ``p_r_eff`` (the dial times the sag factor) ``(n,)``; ``calibration``
    ``(n, 2)`` the factors ``1 + d``.
    """
    k = np.asarray(calibration, float)
    return (
        np.clip(np.asarray(x0, float) * k[..., 0], *VALVE_TRAVEL["x0"]),
        np.clip(np.asarray(p_r_eff, float) * k[..., 1], *VALVE_TRAVEL["p_r"]),
    )
