"""Parameters of the plant: the SI rig, its dimensionless model, and the valve calibrations.

Everything here follows Leung (1989), section 5.6 and appendix I.1, as restated in
``docs/model.md``.  Two levels:

* :class:`RigParams` -- the physical rig in SI units, with the derived scales
  ``omega_h``, ``omega_max``, ``Q_s``, ``A_vmax``, ``I_max`` and ``V_imax``.
* :class:`PlantParams` -- the dimensionless model the plant core integrates
  (``alpha``, ``gamma``, ``c_im``, ``c_em``, ``t_l``, ``tau_v``), defaulting to the
  values the thesis *printed* and simulated with.  ``RigParams().to_plant()``
  recomputes them from the rig (and lands within about 4 % of the printed ones).

Every field of :class:`PlantParams` may be a scalar or an array: the plant core
broadcasts them over a batch, so that each plant of a batch can differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

PSI = 6894.757293168  # Pa per psi

# Appendix I.1: metering-valve turns open -> dimensionless area x0 = A_o / A_vmax.
# 5 turns was measured twice (0.379 and 0.397); the thesis's "desirable" tuning uses 0.379.
METERING_TURNS = np.array([1.0, 2.0, 4.0, 5.0, 6.0, 8.0])
METERING_X0 = np.array([0.098, 0.166, 0.294, 0.379, 0.513, 0.920])


def check_finite(
    name: str,
    value: ArrayLike,
    lo: float = -math.inf,
    hi: float = math.inf,
    lo_open: bool = False,
    hi_open: bool = False,
) -> np.ndarray:
    """Return ``value`` as a float array after checking it is finite and within a range.

    Raises ``ValueError`` naming the argument and its valid range: NaN, inf or an
    out-of-range element are all rejected, never clipped.
    """
    arr = np.asarray(value, dtype=float)

    def rng() -> str:  # formatted only for a message: this check runs at every env step
        lb = "(" if lo_open else "["
        rb = ")" if hi_open or hi == math.inf else "]"
        return f"{lb}{lo:g}, {hi:g}{rb}"

    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite and in {rng()}; got {value!r}")
    bad_lo = arr <= lo if lo_open else arr < lo
    bad_hi = arr >= hi if hi_open else arr > hi
    if np.any(bad_lo) or np.any(bad_hi):
        worst = arr[bad_lo | bad_hi].ravel()[0]
        raise ValueError(f"{name} must be in {rng()}; got {worst:g}")
    return arr


@dataclass(frozen=True)
class PlantParams:
    """Dimensionless parameters of the motor and its load (``docs/model.md``, section 5.6).

    Attributes
    ----------
    alpha : inertia load factor ``J omega_h omega_max / (P_s D_m)``, > 0 (thesis 8.30).
    gamma : viscous load factor ``B omega_max / (P_s D_m)``, > 0 (thesis 0.942).
    c_im : internal (cross-port) leakage ``J C_im omega_h / D_m**2``, >= 0.
    c_em : external leakage ``J C_em omega_h / D_m**2``, >= 0.  The thesis prints only
        ``c_l = c_im + c_em / 2 = 0.08``; it is split in the rig's ratio
        ``C_im : C_em = 8.62 : 0.854``.
    t_l : load-torque factor ``T_l / (P_s D_m)``, >= 0 (thesis 0.058, the friction
        torque).  The load opposes motion (Coulomb), see ``model/equations.py``.
    tau_v : servovalve time constant ``omega_h tau_v`` in units of ``1/omega_h``, > 0.

    Each field is a number, or an array for a batch of plants (one element each, as
    ``oil.params_at_temperature`` and the atlas's builder make them).
    """

    alpha: float | np.ndarray = 8.30
    gamma: float | np.ndarray = 0.942
    c_im: float | np.ndarray = 0.08 * 8.62 / (8.62 + 0.854 / 2)
    c_em: float | np.ndarray = 0.08 * 0.854 / (8.62 + 0.854 / 2)
    t_l: float | np.ndarray = 0.058
    tau_v: float | np.ndarray = 0.441

    def __post_init__(self) -> None:
        """Validate the parameters (:meth:`validate`)."""
        self.validate()

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first parameter outside its valid range."""
        check_finite("alpha", self.alpha, 0.0, lo_open=True)
        check_finite("gamma", self.gamma, 0.0, lo_open=True)
        check_finite("c_im", self.c_im, 0.0)
        check_finite("c_em", self.c_em, 0.0)
        check_finite("t_l", self.t_l, 0.0, 1.0, hi_open=True)
        check_finite("tau_v", self.tau_v, 0.0, lo_open=True)

    @property
    def c_l(self) -> float | np.ndarray:
        """Total leakage coefficient ``c_l = c_im + c_em / 2``."""
        return self.c_im + self.c_em / 2

    def replace(self, **changes: float | np.ndarray) -> PlantParams:
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict (arrays as lists)."""
        return {f.name: np.asarray(getattr(self, f.name)).tolist() for f in fields(self)}


@dataclass(frozen=True)
class RigParams:
    """The Concordia rig of section 5.6 in SI units.

    Derived scales (properties): ``omega_h = sqrt(2 beta D_m**2 / (J V))``,
    ``omega_max = (P_s D_m - T_c) / B``, ``Q_s = D_m omega_max``,
    ``A_vmax = Q_s / (C_d sqrt(P_s / rho))``, ``I_max = A_vmax / (K_x K_v)``,
    ``V_imax = I_max / K_a``.
    """

    P_s: float = 1000 * PSI  # supply pressure, Pa
    rho: float = 867.0  # oil density, kg/m^3
    beta: float = 7.995e8  # bulk modulus, Pa
    J: float = 0.00482  # inertia, kg m^2
    V: float = 1.354e-4  # chamber volume, m^3
    tau_v: float = 3.18e-3  # servovalve time constant, s
    D_m: float = 2.802e-6  # motor displacement, m^3/rad
    T_c: float = 1.12  # Coulomb friction torque, N m
    B: float = 0.0766  # viscous damping, N m s
    K_a: float = 7.78  # amplifier gain, mA/V
    K_xK_v: float = 7.94e-7  # servovalve area gain, m^2/mA
    C_im: float = 8.62e-13  # internal leakage, m^3/(s Pa)
    C_em: float = 8.54e-14  # external leakage, m^3/(s Pa)
    C_d: float = 0.61  # discharge coefficient

    @property
    def omega_h(self) -> float:
        """Hydraulic natural frequency ``sqrt(2 beta D_m**2 / (J V))``, rad/s."""
        return math.sqrt(2 * self.beta * self.D_m**2 / (self.J * self.V))

    @property
    def omega_max(self) -> float:
        """Maximum speed ``(P_s D_m - T_c) / B``, rad/s."""
        return (self.P_s * self.D_m - self.T_c) / self.B

    @property
    def Q_s(self) -> float:
        """Flow at the maximum speed, ``D_m omega_max``, m^3/s."""
        return self.D_m * self.omega_max

    @property
    def A_vmax(self) -> float:
        """Valve area passing ``Q_s`` at ``P_s``, ``Q_s / (C_d sqrt(P_s / rho))``, m^2."""
        return self.Q_s / (self.C_d * math.sqrt(self.P_s / self.rho))

    @property
    def I_max(self) -> float:
        """Rated current in mA."""
        return self.A_vmax / self.K_xK_v

    @property
    def V_imax(self) -> float:
        """Rated input voltage in V."""
        return self.I_max / self.K_a

    def seconds_to_tstar(self, t: float) -> float:
        """Rig time in s -> dimensionless time ``t* = omega_h t``."""
        return self.omega_h * t

    def to_plant(
        self,
        *,
        omega_h: float | None = None,
        omega_max: float | None = None,
        T_l: float | None = None,
    ) -> PlantParams:
        """Dimensionless parameters of this rig.

        ``omega_h`` and ``omega_max`` default to this rig's own; pass the nominal
        rig's to express a drifted rig on the nominal scales (``oil.py``).  ``T_l``
        defaults to the friction torque ``T_c``.
        """
        wh = self.omega_h if omega_h is None else omega_h
        wm = self.omega_max if omega_max is None else omega_max
        tl = self.T_c if T_l is None else T_l
        k = self.J * wh / self.D_m**2
        return PlantParams(
            alpha=self.J * wh * wm / (self.P_s * self.D_m),
            gamma=self.B * wm / (self.P_s * self.D_m),
            c_im=k * self.C_im,
            c_em=k * self.C_em,
            t_l=tl / (self.P_s * self.D_m),
            tau_v=wh * self.tau_v,
        )


def turns_to_x0(turns: ArrayLike) -> np.ndarray:
    """Metering-valve turns open -> ``x0`` by the appendix I.1 calibration.

    Piecewise-linear through the measured points (0 turns -> 0); valid for
    0 to 8 turns.
    """
    t = check_finite("turns", turns, 0.0, 8.0)
    return np.interp(t, np.r_[0.0, METERING_TURNS], np.r_[0.0, METERING_X0])


def x0_to_turns(x0: ArrayLike) -> np.ndarray:
    """Inverse of :func:`turns_to_x0`, valid for 0 <= x0 <= 0.920."""
    x = check_finite("x0", x0, 0.0, float(METERING_X0[-1]))
    return np.interp(x, np.r_[0.0, METERING_X0], np.r_[0.0, METERING_TURNS])


def psi_to_pr(psi: ArrayLike, P_s: float = 1000 * PSI) -> np.ndarray:
    """Relief-valve setting in psi -> ``p_r = P_r / P_s`` (100 psi -> 0.1 on the rig)."""
    return np.asarray(psi, dtype=float) * PSI / P_s


def pr_to_psi(p_r: ArrayLike, P_s: float = 1000 * PSI) -> np.ndarray:
    """``p_r`` -> relief-valve setting in psi."""
    return np.asarray(p_r, dtype=float) * P_s / PSI


# rig time t (s) -> dimensionless t* = OMEGA_H t, for the rig of the thesis
OMEGA_H = RigParams().omega_h
