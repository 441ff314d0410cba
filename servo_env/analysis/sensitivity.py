"""How far the zone moves when the plant is not its model: margin and best-tuning shifts.

A tuner that keeps the nominal model (the atlas) chooses the tuning of best nominal zone
margin; on a plant whose parameter ``q`` is off by a factor ``1 + d`` the true margin
of that choice is what it earns.  At conditions ``c`` (input ``v_off + v_amp sin``, load
``t_l``, oil temperature ``T``) and on a tuning grid ``u = (x0, p_r)``:

    m_0(u, c)  the zone margin min(G - G_c, P_c - P) dB of the nominal plant,
    m_q(u, c)  the same for the plant with q scaled by (1 + d): both circuits move,
               the conventional reference G_c, P_c included;
    shift      = mean_u |m_q(u, c) - m_0(u, c)|                        (dB)
    regret     = max_u m_q(u, c) - m_q(argmax_u m_0(u, c), c) >= 0      (dB)

``regret`` is the margin a tuner loses by trusting the nominal model at that condition;
``shift`` what an atlas of the nominal plant misreports.  The parameters ``q``:

* the fields of ``PlantParams`` other than the load (``alpha``, the load's inertia;
  ``gamma``, its viscous friction; the leakages ``c_im``, ``c_em``; ``tau_v``, the
  servovalve's time constant), each scaled before the oil's temperature moves
  ``gamma`` and the leakages (``model.oil.params_at_temperature``);
* the two valves' calibrations (:data:`CALIBRATIONS`): the metering orifice opens to
  ``x0 (1 + d)`` and the relief valve sets ``p_r (1 + d)`` for the set-point ``(x0,
  p_r)``; the conventional circuit has neither, so its reference stays.

The gains and peaks are ``servo_env.analysis.zone.evaluate``'s (the periodic map's peak,
as the atlas's).  The command line is ``servo_env.cli.sensitivity``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servo_env.analysis.zone import evaluate
from servo_env.model.oil import params_at_temperature
from servo_env.model.params import PlantParams, check_finite

FIELDS = ("alpha", "gamma", "c_im", "c_em", "tau_v")
CALIBRATIONS = ("x0_calibration", "p_r_calibration")
PARAMETERS = FIELDS + CALIBRATIONS
# The probe's conditions: the atlas's range of offsets and amplitude ratios, the thesis's
# friction load, the nominal and a warm oil.  (v_off, v_amp, t_l, temperature)
CONDITIONS = tuple(
    (v, r * v, 0.058, t) for v in (0.12, 0.2, 0.28) for r in (0.4, 0.65) for t in (45.0, 60.0)
)
X0_GRID = tuple(np.geomspace(0.05, 1.5, 16))
P_R_GRID = tuple(np.linspace(0.0, 0.5, 6))


@dataclass(frozen=True)
class Sensitivity:
    """One parameter scaled by ``1 + d``: per condition, the shift and the regret (dB)."""

    parameter: str
    d: float
    shift: np.ndarray  # (n_conditions,)
    regret: np.ndarray  # (n_conditions,)
    best_nominal: np.ndarray  # (n_conditions, 2): (x0, p_r) of best nominal margin
    best_true: np.ndarray  # (n_conditions, 2): of best margin on the scaled plant

    def summary(self) -> dict:
        """Means and maxima over the conditions, JSON-ready."""
        return {
            "parameter": self.parameter,
            "d": self.d,
            "shift_mean_db": float(self.shift.mean()),
            "shift_max_db": float(self.shift.max()),
            "regret_mean_db": float(self.regret.mean()),
            "regret_max_db": float(self.regret.max()),
        }


def margins(
    parameter: str | None = None,
    d: float = 0.0,
    conditions=CONDITIONS,
    x0=X0_GRID,
    p_r=P_R_GRID,
    params: PlantParams | None = None,
) -> np.ndarray:
    """Zone margins ``(n_conditions, len(x0), len(p_r))`` dB, ``parameter`` scaled by ``1 + d``.

    ``parameter`` None (or ``d`` 0): the nominal plant ``params`` (default ``PlantParams()``).
    """
    if parameter is not None and parameter not in PARAMETERS:
        raise ValueError(f"parameter must be one of {', '.join(PARAMETERS)}; got {parameter!r}")
    d = float(check_finite("d", d, -0.9, 9.0))
    cond = np.asarray(conditions, float)
    if cond.ndim != 2 or cond.shape[1] != 4:
        raise ValueError(
            f"conditions must be rows (v_off, v_amp, t_l, temperature); got shape {cond.shape}"
        )
    base = PlantParams() if params is None else params
    if parameter in FIELDS:
        base = base.replace(**{parameter: getattr(base, parameter) * (1.0 + d)})
    kx = 1.0 + d if parameter == "x0_calibration" else 1.0
    kp = 1.0 + d if parameter == "p_r_calibration" else 1.0
    x = np.asarray(x0, float)[None, :, None] * kx
    p = np.asarray(p_r, float)[None, None, :] * kp
    v_off, v_amp, t_l, temp = (cond[:, j][:, None, None] for j in range(4))
    pp = params_at_temperature(temp, base.replace(t_l=t_l))
    shape = np.broadcast_shapes(x.shape, p.shape, v_off.shape)
    new = evaluate(pp, "new", x, p, v_off, v_amp, method="periodic")
    ref_pp = params_at_temperature(cond[:, 3], base.replace(t_l=cond[:, 2]))
    ref = evaluate(ref_pp, "conventional", 1.0, 0.0, cond[:, 0], cond[:, 1], method="periodic")
    g_c, p_c = (np.asarray(a)[:, None, None] for a in (ref.gain_db, ref.peak_db))
    return np.broadcast_to(np.minimum(new.gain_db - g_c, p_c - new.peak_db), shape)


def sensitivity(
    parameter: str,
    d: float,
    conditions=CONDITIONS,
    x0=X0_GRID,
    p_r=P_R_GRID,
    nominal: np.ndarray | None = None,
) -> Sensitivity:
    """The shift and the regret of ``parameter`` scaled by ``1 + d`` (module docstring).

    ``nominal``: :func:`margins` of the nominal plant on the same grid, if already made.
    """
    m0 = margins(None, 0.0, conditions, x0, p_r) if nominal is None else nominal
    mq = margins(parameter, d, conditions, x0, p_r)
    n = len(m0)
    flat0, flatq = m0.reshape(n, -1), mq.reshape(n, -1)
    k0, kq = flat0.argmax(axis=1), flatq.argmax(axis=1)
    r = np.arange(n)
    grid = np.stack(np.meshgrid(np.asarray(x0, float), np.asarray(p_r, float), indexing="ij"), -1)
    grid = grid.reshape(-1, 2)
    return Sensitivity(
        parameter=parameter,
        d=float(d),
        shift=np.abs(flatq - flat0).mean(axis=1),
        regret=flatq[r, kq] - flatq[r, k0],
        best_nominal=grid[k0],
        best_true=grid[kq],
    )
