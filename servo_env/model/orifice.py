"""Turbulent orifice flow, regularised at zero pressure drop.

The thesis's orifices pass ``q = sqrt(2) x sqrt(dp)`` (dimensionless, ``docs/model.md``).
``sqrt`` has infinite slope at ``dp = 0``, which makes the model infinitely stiff
wherever a pressure drop vanishes (the null region, a relief valve at its setting).
Two choices the thesis leaves open are made here:

* **Regularisation.**  ``sqrt|dp|`` is replaced by

  ``s(dp) = dp / (dp**2 + delta**2) ** (1/4)``

  which equals ``sign(dp) sqrt|dp|`` to relative ``O((delta/dp)**2)`` once
  ``|dp| >> delta`` and is linear (laminar, slope ``delta**-1/2``) below it.
  ``delta`` defaults to ``DELTA = 1e-3`` (1 psi at ``P_s`` = 1000 psi); halving it
  moves the frequency response by less than 0.05 dB (``tests/test_plant.py``).
* **Reverse flow.**  A servovalve metering edge is an open orifice: it passes
  flow in either direction, so ``s`` is odd.  A relief valve is a check valve
  above its cracking pressure: it passes no reverse flow, so it uses
  ``s(max(dp, 0))``.
"""

from __future__ import annotations

import math

from numba import njit

SQRT2 = math.sqrt(2.0)
DELTA = 1e-3


@njit(cache=True, inline="always", error_model="numpy")
def signed_sqrt(dp: float, delta: float) -> float:
    """``s(dp) = dp / (dp**2 + delta**2) ** (1/4)``: odd, regularised ``sign(dp) sqrt|dp|``."""
    return dp / math.sqrt(math.sqrt(dp * dp + delta * delta))


@njit(cache=True, inline="always", error_model="numpy")
def orifice_flow(area: float, dp: float, delta: float) -> float:
    """Servovalve metering edge: ``q = sqrt(2) * area * s(dp)``, reverse flow allowed."""
    return SQRT2 * area * signed_sqrt(dp, delta)


@njit(cache=True, inline="always", error_model="numpy")
def relief_drop(dp: float) -> float:
    """Drop the relief valve passes, ``max(dp, 0)`` for ``dp = p - p_r``: no reverse flow."""
    return max(dp, 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def relief_flow(area: float, dp: float, delta: float) -> float:
    """Metering orifice in series with the relief valve, ``dp = p - p_r``.

    ``q = sqrt(2) * area * s(max(dp, 0))``: no flow below the setting, none reversed.
    """
    return orifice_flow(area, relief_drop(dp), delta)
