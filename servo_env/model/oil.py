"""Oil temperature: viscosity law and the plant parameters it moves.

The rig's oil is Shell Tellus 46, an ISO VG 46 mineral oil.  Its kinematic
viscosity follows the ASTM D341 (Walther) relation

    log10(log10(nu + 0.7)) = A - B log10(T)        (nu in cSt, T in K)

through two catalogue points, 46 cSt at 40 degC and 6.8 cSt at 100 degC.

**Nominal temperature.**  The thesis kept readings at 40-50 degC; the rig's
section 5.6 parameters are taken to hold at ``T_NOMINAL = 45 degC``, the middle
of that band.  At another temperature ``T``:

* viscous damping scales with viscosity, ``B(T) = B * nu(T) / nu(T_nom)``;
* laminar leakage scales with its inverse, ``C(T) = C * nu(T_nom) / nu(T)``;
* the scales (``omega_h``, ``omega_max``, ``Q_s``, ``P_s``) stay at the nominal rig,
  so a drifted plant is the same dimensionless model with other ``gamma`` and
  ``c_im``/``c_em`` while every sensor reading keeps its meaning.

Density, bulk modulus and the Coulomb friction are held constant: the thesis
gives no temperature data for them, and their drift over 20-80 degC (a few %)
is small beside the viscosity's (a factor of about 4 between 40 and 80 degC,
12 between 20 and 80).
"""

from __future__ import annotations

import math

import numpy as np

from servo_env.model.params import PlantParams, RigParams, check_finite

T_NOMINAL = 45.0  # degC
NU_40 = 46.0  # cSt at 40 degC (ISO VG 46)
NU_100 = 6.8  # cSt at 100 degC
T_RANGE = (0.0, 120.0)  # degC, where the Walther fit through the two points is trusted


def _walther_coefficients(nu1=NU_40, t1=40.0, nu2=NU_100, t2=100.0):
    y1 = math.log10(math.log10(nu1 + 0.7))
    y2 = math.log10(math.log10(nu2 + 0.7))
    x1 = math.log10(t1 + 273.15)
    x2 = math.log10(t2 + 273.15)
    b = (y1 - y2) / (x2 - x1)
    return y1 + b * x1, b


_A, _B = _walther_coefficients()


def viscosity_cst(T_c):
    """Kinematic viscosity in cSt at ``T_c`` degC by ASTM D341 (Walther).

    ``nu = 10 ** (10 ** (A - B log10(T + 273.15))) - 0.7``.
    """
    T = check_finite("temperature", T_c, *T_RANGE)
    return 10.0 ** (10.0 ** (_A - _B * np.log10(T + 273.15))) - 0.7


_NU_NOMINAL = viscosity_cst(T_NOMINAL)  # every env reset builds a table through the ratio


def viscosity_ratio(T_c):
    """``nu(T) / nu(T_NOMINAL)``."""
    return viscosity_cst(T_c) / _NU_NOMINAL


def params_at_temperature(T_c, base: PlantParams | None = None) -> PlantParams:
    """Dimensionless parameters at oil temperature ``T_c`` (degC), scales held nominal.

    ``gamma -> gamma * r``, ``c_im -> c_im / r``, ``c_em -> c_em / r`` with
    ``r = nu(T)/nu(T_nom)``; ``alpha``, ``t_l`` and ``tau_v`` unchanged.  ``T_c``
    may be an array (one plant per element).
    """
    base = PlantParams() if base is None else base
    r = viscosity_ratio(T_c)
    return base.replace(gamma=base.gamma * r, c_im=base.c_im / r, c_em=base.c_em / r)


def rig_at_temperature(T_c, rig: RigParams | None = None) -> RigParams:
    """The SI rig with ``B`` and the leakages moved to oil temperature ``T_c`` (scalar)."""
    from dataclasses import replace

    rig = RigParams() if rig is None else rig
    r = float(viscosity_ratio(T_c))
    return replace(rig, B=rig.B * r, C_im=rig.C_im / r, C_em=rig.C_em / r)
