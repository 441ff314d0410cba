"""A scenario tabulated on the control-interval grid: what the core reads each step.

Row ``r`` of a table holds interval ``k = r - 1`` (row 0 is the warm-up interval
before ``t = 0``): the command's offset, amplitude and their rates at the
interval's start (what the plant is driven with), and the condition at its
midpoint (what the plant's parameters and the reward use) with the oil's
``gamma``, ``c_im``, ``c_em`` at that temperature.
"""

from __future__ import annotations

import numpy as np

from servo_env.model.oil import viscosity_ratio
from servo_env.model.params import OMEGA_H, PlantParams
from servo_env.scenarios.scenario import Scenario

(C_OFF, C_OFF_RATE, C_AMP, C_AMP_RATE, C_VOFF, C_VAMP, C_TL, C_TEMP, C_GAMMA, C_CIM, C_CEM) = range(
    11
)
N_COL = 11


def build_table(sc: Scenario, rows: int, dt: float, base: PlantParams) -> np.ndarray:
    """Rows ``0..rows-1`` for intervals ``k = -1, 0, ...`` of ``dt`` s (row 0: the warm-up)."""
    k = np.arange(-1, rows - 1)
    t0 = k * dt
    tm = t0 + 0.5 * dt
    # Start-of-interval values on the segment the interval lies in (a breakpoint that
    # rounding put a hair after the boundary still counts as on it).
    tq = t0 + 1e-9 * dt
    v0 = sc.values(tq)
    r0 = sc.rates(tq)
    vm = sc.values(tm)
    tab = np.empty((rows, N_COL))
    off, amp = v0["v_off"], v0["v_amp"]
    off_rate, amp_rate = r0["v_off"] / OMEGA_H, r0["v_amp"] / OMEGA_H
    if sc.waveform == "two_step":
        s = np.where(np.sin(np.pi * tm / sc.hold + sc.phase) >= 0.0, 1.0, -1.0)
        tab[:, C_OFF] = off + s * amp
        tab[:, C_OFF_RATE] = off_rate + s * amp_rate
        tab[:, C_AMP] = 0.0
        tab[:, C_AMP_RATE] = 0.0
    else:
        tab[:, C_OFF] = off
        tab[:, C_OFF_RATE] = off_rate
        tab[:, C_AMP] = amp
        tab[:, C_AMP_RATE] = amp_rate
    tab[:, C_VOFF] = vm["v_off"]
    tab[:, C_VAMP] = vm["v_amp"]
    tab[:, C_TL] = vm["t_l"]
    tab[:, C_TEMP] = vm["temperature"]
    r = viscosity_ratio(vm["temperature"])
    tab[:, C_GAMMA] = base.gamma * r
    tab[:, C_CIM] = base.c_im / r
    tab[:, C_CEM] = base.c_em / r
    return tab
