"""Property tests over the documented parameter ranges (hypothesis).

Ranges: alpha 2-20, gamma 0.2-3, c_im 0-0.3, c_em 0-0.05, t_l 0-0.3, tau_v 0.1-1.5,
either configuration, x0 0.05-2, p_r 0-0.6; inputs sine/square/const with v_off
-0.5..0.5, v_amp 0..0.5, w* 0.05..3.  Run with ``-s`` to see the worst values seen.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from servo_env.model import equations, equilibrium, integrator, packing, signals
from servo_env.model.params import PlantParams

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# With the vacuum floor (cavitation=True) the exact solution cannot pass P_CAV (the
# falling rate vanishes there); DP5 steps overshot it by up to 4.3e-6 (24,000 random
# runs) until the core projected accepted states and interpolated samples onto the
# floor.  Held now to rounding.
CAV_TOL = 1e-12
# The spool is a first-order lag, which never passes its input; but DP5 controls each
# step's local error to atol + rtol |x_v| per component, and the samples come from a
# cubic Hermite interpolant between steps, so a sample may pass the command's range by
# a few times that scale (measured 1.2e-7 = 2.4 (atol + rtol |x_v|) at v_off 0.5,
# v_amp 7.9e-7; 1.05e-9 = 1.05 atol at v_off 0).  Ten times the scale is the slack.
SPOOL_SLACK = 10.0

WORST = {
    "p_min - P_CAV (floored)": np.inf,
    "p_min (thesis)": np.inf,
    "p_max": -np.inf,
    "|p|_max / energy bound": 0.0,
    "rhs at equilibrium": 0.0,
}


def teardown_module(module):
    print("\nworst seen in test_properties:", {k: float(v) for k, v in WORST.items()})


def fl(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


plant_params = st.builds(
    PlantParams,
    alpha=fl(2, 20),
    gamma=fl(0.2, 3),
    c_im=fl(0, 0.3),
    c_em=fl(0, 0.05),
    t_l=fl(0, 0.3),
    tau_v=fl(0.1, 1.5),
)
configs = st.sampled_from(["conventional", "new"])


@SETTINGS
@given(
    pp=plant_params,
    config=configs,
    x0=fl(0.05, 2.0),
    p_r=fl(0.0, 0.6),
    kind=st.sampled_from(["sine", "square", "const"]),
    v_off=fl(-0.5, 0.5),
    v_amp=fl(0.0, 0.5),
    w=fl(0.05, 3.0),
    p1=fl(0.0, 1.0),
    p2=fl(0.0, 1.0),
    cavitation=st.booleans(),
)
def test_simulation_bounded(pp, config, x0, p_r, kind, v_off, v_amp, w, p1, p2, cavitation):
    """30 t* from rest at arbitrary chamber pressures: finite, |p| within the energy bound,
    and with the vacuum floor never below vacuum.

    Bound on |p| (pressures above supply are the motor pumping against a closing valve;
    without the floor, pressures below tank are the motor pumping a chamber out): with
    E = alpha phi**2 / 2 + (p1**2 + p2**2) / alpha, the lossless exchange between the
    motor's inertia and the two oil springs conserves E (dp/dt* carries alpha/2,
    dphi/dt* 1/alpha; leakage and friction only dissipate), so a chamber starting at
    |p| <= 1 reaches at most p**2 <= 2 + alpha**2 phi_max**2 / 2 when both springs'
    energy and the peak kinetic energy end up in it.  The sign of p does not enter E,
    so the bound holds below tank pressure as above supply.  The supply can add energy
    during the event, so this is an engineering bound, not a theorem: measured
    |p|_max / bound <= 0.81 over 24,000 random runs with the floor (worst p_max 4.46,
    at alpha ~18 with a square input).
    """
    prm = packing.pack_params(1, pp, config=config, x0=x0, p_r=p_r, cavitation=cavitation)
    inp = signals.pack_input(1, kind=kind, v_off=v_off, v_amp=v_amp, w=w)
    state = integrator.PlantState([[0.0, p1, p2, 0.0]])
    out = integrator.simulate(state, prm, inp, 30.0, 300)[0]
    assert np.isfinite(out).all()
    p = out[:, packing.P1 : packing.P2 + 1]
    phi_max = np.abs(out[:, packing.PHI]).max()
    bound = np.sqrt(2.0 + pp.alpha**2 * phi_max**2 / 2)
    WORST["p_max"] = max(WORST["p_max"], p.max())
    WORST["|p|_max / energy bound"] = max(WORST["|p|_max / energy bound"], np.abs(p).max() / bound)
    assert np.abs(p).max() <= bound
    if cavitation:
        WORST["p_min - P_CAV (floored)"] = min(
            WORST["p_min - P_CAV (floored)"], p.min() - packing.P_CAV
        )
        assert p.min() >= packing.P_CAV - CAV_TOL
    else:
        WORST["p_min (thesis)"] = min(WORST["p_min (thesis)"], p.min())
    # The spool follows the command: |x_v| never exceeds the command's own range by more
    # than the integrator's error scale (SPOOL_SLACK).
    rng_cmd = abs(v_off) + v_amp
    slack = SPOOL_SLACK * (integrator.ATOL + integrator.RTOL * rng_cmd)
    assert np.abs(out[:, packing.X_V]).max() <= rng_cmd + slack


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
    prm = packing.pack_params(1, pp, config=config, x0=x0, p_r=p_r)
    y = equilibrium.equilibrium(prm, i)
    inp = signals.pack_input(1, kind="const", v_off=i, v_amp=0.0)
    r = equations.rhs_batch(np.zeros(1), y, prm, inp, np.array([1.0 if i >= 0 else -1.0]))
    WORST["rhs at equilibrium"] = max(WORST["rhs at equilibrium"], np.abs(r).max())
    assert np.abs(r).max() < 1e-8
    assert y[0, packing.X_V] == i
    p = y[0, packing.P1 : packing.P2 + 1]
    assert p.min() >= packing.P_CAV
    assert p.max() <= 1.0 + 1e-12
    assert y[0, packing.PHI] * np.sign(i) >= -1e-15
