"""Property tests over the documented parameter ranges (hypothesis).

Ranges: alpha 2-20, gamma 0.2-3, c_im 0-0.3, c_em 0-0.05, t_l 0-0.3, tau_v 0.1-1.5,
either configuration, x0 0.05-2, p_r 0-0.6; inputs sine/square/const with v_off
-0.5..0.5, v_amp 0..0.5, w* 0.05..3.  Run with ``-s`` to see the worst values seen.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from servo_env import equilibrium, plant, signals
from servo_env.params import PlantParams

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

# The exact solution cannot pass P_CAV (the falling rate vanishes there); DP5 steps
# overshot it by up to 4.3e-6 (24,000 random runs) until the core projected accepted
# states and interpolated samples onto the floor.  Held now to rounding.
CAV_TOL = 1e-12

WORST = {"p_min - P_CAV": np.inf, "p_max": -np.inf, "p_max / energy bound": 0.0,
         "rhs at equilibrium": 0.0}


def teardown_module(module):
    print("\nworst seen in test_properties:", {k: float(v) for k, v in WORST.items()})


def fl(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


plant_params = st.builds(PlantParams, alpha=fl(2, 20), gamma=fl(0.2, 3), c_im=fl(0, 0.3),
                         c_em=fl(0, 0.05), t_l=fl(0, 0.3), tau_v=fl(0.1, 1.5))
configs = st.sampled_from(["conventional", "new"])


@SETTINGS
@given(pp=plant_params, config=configs, x0=fl(0.05, 2.0), p_r=fl(0.0, 0.6),
       kind=st.sampled_from(["sine", "square", "const"]), v_off=fl(-0.5, 0.5),
       v_amp=fl(0.0, 0.5), w=fl(0.05, 3.0), p1=fl(0.0, 1.0), p2=fl(0.0, 1.0))
def test_simulation_bounded(pp, config, x0, p_r, kind, v_off, v_amp, w, p1, p2):
    """30 t* from rest at arbitrary chamber pressures: finite, above vacuum, bounded above.

    Upper bound (pressures above supply are the motor pumping against a closing valve):
    with E = alpha phi**2 / 2 + (p1**2 + p2**2) / alpha, the lossless exchange
    between the motor's inertia and the two oil springs conserves E (dp/dt* carries
    alpha/2, dphi/dt* 1/alpha), so a chamber starting at <= 1 reaches at most
    p**2 <= 2 + alpha**2 phi_max**2 / 2 when both springs' energy and the peak kinetic
    energy end up in it.  The supply can add energy during the event, so this is an
    engineering bound, not a theorem: measured p_max / bound <= 0.81 over 24,000 random
    runs (worst p_max 4.46, at alpha ~18 with a square input).
    """
    prm = plant.pack_params(1, pp, config=config, x0=x0, p_r=p_r)
    inp = signals.pack_input(1, kind=kind, v_off=v_off, v_amp=v_amp, w=w)
    state = plant.PlantState([[0.0, p1, p2, 0.0]])
    out = plant.simulate(state, prm, inp, 30.0, 300)[0]
    assert np.isfinite(out).all()
    p = out[:, plant.P1:plant.P2 + 1]
    phi_max = np.abs(out[:, plant.PHI]).max()
    bound = np.sqrt(2.0 + pp.alpha**2 * phi_max**2 / 2)
    WORST["p_min - P_CAV"] = min(WORST["p_min - P_CAV"], p.min() - plant.P_CAV)
    WORST["p_max"] = max(WORST["p_max"], p.max())
    WORST["p_max / energy bound"] = max(WORST["p_max / energy bound"], p.max() / bound)
    assert p.min() >= plant.P_CAV - CAV_TOL
    assert p.max() <= bound
    # The spool follows the command: |x_v| never exceeds the command's own range.
    assert np.abs(out[:, plant.X_V]).max() <= abs(v_off) + v_amp + 1e-9


# |i| >= 1e-6: below ~1e-12 the plant's pressure level is undetermined when c_em = 0 (no
# path to tank at a closed valve) and equilibrium() returns non-physical pressures
# (e.g. p1 = p2 = 897 for the conventional default with c_em = 0 at i = 0) -- a servo_env
# issue, reported and pinned as an xfail in test_equilibrium.py.
nonzero_command = st.one_of(fl(1e-6, 0.6), fl(-0.6, -1e-6))


@SETTINGS
@given(pp=plant_params, config=configs, x0=fl(0.05, 2.0), p_r=fl(0.0, 0.6), i=nonzero_command)
def test_equilibrium_is_fixed_point(pp, config, x0, p_r, i):
    """The static equilibrium zeroes the full rhs (all four rates) to 1e-8, lies in the
    physical pressure range, and turns the motor the commanded way (or not at all).

    (Newton aims at 1e-12 and accepts 1e-6; measured worst here ~1e-12.)
    """
    prm = plant.pack_params(1, pp, config=config, x0=x0, p_r=p_r)
    y = equilibrium.equilibrium(prm, i)
    inp = signals.pack_input(1, kind="const", v_off=i, v_amp=0.0)
    r = plant.rhs_batch(np.zeros(1), y, prm, inp, np.array([1.0 if i >= 0 else -1.0]))
    WORST["rhs at equilibrium"] = max(WORST["rhs at equilibrium"], np.abs(r).max())
    assert np.abs(r).max() < 1e-8
    assert y[0, plant.X_V] == i
    p = y[0, plant.P1:plant.P2 + 1]
    assert p.min() >= plant.P_CAV and p.max() <= 1.0 + 1e-12
    assert y[0, plant.PHI] * np.sign(i) >= -1e-15
