"""The batched plant core: integrator accuracy, modelling choices, robustness."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from servo_env.analysis import frequency
from servo_env.model import equations, equilibrium, integrator, orifice, packing, signals
from servo_env.model.params import PlantParams

CONFIGS = {
    "conventional": {"config": "conventional"},
    "new": {"config": "new", "x0": 0.379, "p_r": 0.1},
}


def start(prm, i):
    """State at the static equilibrium of command ``i`` (the Bode test's initial state)."""
    return integrator.PlantState(equilibrium.equilibrium(prm, i))


def run(prm, inp, y0, duration, n_samples, **kw):
    st = integrator.PlantState(np.array(y0, dtype=float))
    out = integrator.simulate(st, prm, inp, duration, n_samples, **kw)
    return out, st


def reference(prm_row, inp_row, y0, t_eval):
    """Radau at rtol 1e-9 on the plant's own rhs (t_dcv = 0, so the route is ignored)."""
    dy = np.empty(packing.N_STATE)

    def f(t, y):
        equations.rhs(t, y, prm_row, inp_row, 1.0, dy)
        return dy.copy()

    sol = solve_ivp(f, (0.0, t_eval[-1]), y0, method="Radau", rtol=1e-9, atol=1e-11, t_eval=t_eval)
    assert sol.success, sol.message
    return sol.y.T


# --------------------------------------------------------------------------- accuracy


@pytest.mark.parametrize("cfg", sorted(CONFIGS))
@pytest.mark.parametrize("w", [0.5, 1.5])
def test_integrator_matches_radau(cfg, w):
    """DP5 at the default rtol 1e-7 agrees with Radau (rtol 1e-9) to < 1e-4 in p1, p2, phi.

    Bode-test run: thesis input 0.15 + 0.1 sin(w t*) from the equilibrium at 0.15,
    three cycles, 100 samples per cycle (the Hermite-interpolated samples are checked,
    not just step ends).  Measured error is ~1e-6, so 1e-4 leaves margin for platforms
    while still catching a wrong tableau or interpolant (errors ~1e-2).
    """
    prm = packing.pack_params(1, **CONFIGS[cfg])
    inp = signals.pack_input(1, kind="sine", v_off=0.15, v_amp=0.1, w=w)
    y0 = equilibrium.equilibrium(prm, 0.15)[0]
    duration = 3 * 2 * np.pi / w
    m = 300
    out, st = run(prm, inp, y0[None], duration, m)
    t_eval = duration * np.arange(1, m + 1) / m
    ref = reference(prm[0], inp[0], y0, t_eval)
    err = np.abs(out[0] - ref).max(axis=0)
    assert err[[packing.P1, packing.P2, packing.PHI]].max() < 1e-4, err
    assert err[packing.X_V] < 1e-4, err
    # The motor really moved: the run is not trivially at rest.
    assert np.ptp(out[0, :, packing.PHI]) > 0.05
    # The last sample is the new state and the clock advanced.
    np.testing.assert_array_equal(out[0, -1], st.y[0])
    assert st.t[0] == pytest.approx(duration)


def test_chunked_equals_one_call():
    """Advancing in pieces (warm-started step size) gives the same trajectory to ~tolerance."""
    prm = packing.pack_params(1, **CONFIGS["new"])
    inp = signals.pack_input(1, kind="sine", v_off=0.15, v_amp=0.1, w=0.5)
    y0 = equilibrium.equilibrium(prm, 0.15)
    whole, _ = run(prm, inp, y0, 20.0, 20)
    st = integrator.PlantState(y0)
    pieces = np.concatenate([integrator.simulate(st, prm, inp, 1.0, 1) for _ in range(20)], axis=1)
    np.testing.assert_allclose(pieces, whole, atol=1e-5)


# --------------------------------------------------------------------------- modelling choices


W_REG = np.array([0.1, 0.3, 0.5, 0.7, 1.0, 2.0])


@pytest.mark.parametrize("cfg", sorted(CONFIGS))
def test_regularisation_insensitive(cfg):
    """Halving the sqrt regularisation delta, or the friction's phi_eps, moves AR < 0.05 dB.

    orifice.py promises this for delta; the same must hold for the Coulomb-friction
    regularisation (plant.py), so that neither modelling choice shapes the Bode plot.
    Measured: < 3e-4 dB for delta, < 0.005 dB for phi_eps (at the conventional resonance,
    where phi's trough comes closest to zero).
    """
    n = len(W_REG)
    base = packing.pack_params(n, **CONFIGS[cfg])
    half_delta = packing.pack_params(n, **CONFIGS[cfg], delta=orifice.DELTA / 2)
    half_eps = packing.pack_params(n, **CONFIGS[cfg], phi_eps=packing.PHI_EPS / 2)
    res = frequency.sine_dwell(np.concatenate([base, half_delta, half_eps]), np.tile(W_REG, 3))
    assert res.converged.all()
    ar = res.ar_db.reshape(3, n)
    assert np.abs(ar[1] - ar[0]).max() < 0.05, ar[1] - ar[0]
    assert np.abs(ar[2] - ar[0]).max() < 0.05, ar[2] - ar[0]
    ph = res.phase_deg.reshape(3, n)
    assert np.abs(ph[1:] - ph[0]).max() < 0.5  # degrees


def test_signed_sqrt_regularisation():
    """s(dp) -> sign(dp) sqrt|dp| for |dp| >> delta, linear with slope delta**-1/2 near 0."""
    d = orifice.DELTA
    for dp in (0.05, 0.3, 1.0):
        assert orifice.signed_sqrt(dp, d) == pytest.approx(np.sqrt(dp), rel=(d / dp) ** 2)
        assert orifice.signed_sqrt(-dp, d) == -orifice.signed_sqrt(dp, d)
    assert orifice.signed_sqrt(1e-9, d) == pytest.approx(1e-9 / np.sqrt(d), rel=1e-6)
    # The relief valve passes no reverse flow; the servovalve edge does.
    assert orifice.relief_flow(0.4, -0.2, d) == 0.0
    assert orifice.orifice_flow(0.4, -0.2, d) < 0.0


# --------------------------------------------------------------------------- DCV delay

T_DCV = 1.11  # 8 ms in t* (appendix I.6)
W_X = 0.3  # zero-crossing input 0 + 0.3 sin(0.3 t*)


def _crossings(t, x):
    """Times where x changes sign (linear interpolation between samples)."""
    k = np.flatnonzero(np.sign(x[1:]) != np.sign(x[:-1]))
    return t[k] - x[k] * (t[k + 1] - t[k]) / (x[k + 1] - x[k])


def _zero_crossing_run(t_dcv, duration=3 * 2 * np.pi / W_X, m=4000, cavitation=False):
    prm = packing.pack_params(
        1, config="new", x0=0.379, p_r=0.1, t_dcv=t_dcv, cavitation=cavitation
    )
    inp = signals.pack_input(1, kind="sine", v_off=0.0, v_amp=0.3, w=W_X)
    out, st = run(prm, inp, equilibrium.equilibrium(prm, 0.0), duration, m)
    t = duration * np.arange(1, m + 1) / m
    return t, out[0], st


def test_dcv_delay_default_off():
    assert packing.pack_params(1)[0, packing.P_TDCV] == 0.0


def test_dcv_delay_lags_motor_reversal():
    """With an 8 ms DCV the motor reverses later: the supply keeps feeding the old chamber.

    Input 0 + 0.3 sin(0.3 t*) crosses zero every 10.5 t*.  Ideal switch: phi crosses
    zero ~1.55 t* after x_v (inertia).  With t_dcv = 1.11 the route changes 1.11 t*
    after x_v's sign, so phi must reverse later, by more than 0.3 t* (measured 0.63-0.74)
    but by no more than the delay itself (the old chamber's feed |x_v| is small then).
    """
    t, a, _ = _zero_crossing_run(0.0)
    _, b, st = _zero_crossing_run(T_DCV)
    assert np.isfinite(b).all()
    assert np.isfinite(st.y).all()
    xa, xb = _crossings(t, a[:, packing.X_V]), _crossings(t, b[:, packing.X_V])
    np.testing.assert_allclose(xa, xb, atol=1e-6)  # the spool does not care about the DCV
    pa, pb = _crossings(t, a[:, packing.PHI]), _crossings(t, b[:, packing.PHI])
    assert len(pa) == len(pb) == len(xa) == 5
    extra = (pb - xb) - (pa - xa)
    assert np.all(extra > 0.3), extra
    assert np.all(extra < T_DCV), extra


def _fastest_pressure_change(out, t):
    return np.abs(np.diff(out[:, packing.P1 : packing.P2 + 1], axis=0)).max() / (t[1] - t[0])


def test_dcv_delay_shock_needs_the_vacuum_floor():
    """Appendix III's change-over shock shows in the floored model, not in the thesis's.

    With the vacuum floor the old inlet chamber cannot fall below -0.0147 while the
    route is late, so the change-over slams it: the fastest pressure change is > 20 %
    above the ideal switch's (measured 0.95 vs 0.65 per t*).  Without a floor the same
    chamber sinks to -0.47 P_s instead (-0.61 with the ideal switch: this input crosses
    the null region, where the thesis's equations leave the pressure free), which
    absorbs the change-over: the fastest change is within 10 % of the ideal switch's
    (measured 0.716 vs 0.729 per t*).
    """
    rates = {}
    for cav in (False, True):
        t, a, _ = _zero_crossing_run(0.0, cavitation=cav)
        _, b, _ = _zero_crossing_run(T_DCV, cavitation=cav)
        rates[cav] = (_fastest_pressure_change(a, t), _fastest_pressure_change(b, t))
    ideal, late = rates[True]
    assert late > 1.2 * ideal, rates
    ideal, late = rates[False]
    assert abs(late / ideal - 1.0) < 0.1, rates


def test_dcv_route_state_lags_spool():
    """The route held in PlantState.aux changes t_dcv after x_v changes sign, not before."""
    t, a, _ = _zero_crossing_run(0.0)
    t_x = _crossings(t, a[:, packing.X_V])[0]  # first x_v crossing, positive -> negative
    for t_dcv, before, after in ((0.0, -1.0, -1.0), (T_DCV, 1.0, -1.0)):
        prm = packing.pack_params(1, config="new", x0=0.379, p_r=0.1, t_dcv=t_dcv)
        inp = signals.pack_input(1, kind="sine", v_off=0.0, v_amp=0.3, w=W_X)
        st = start(prm, 0.0)
        integrator.simulate(st, prm, inp, t_x + 0.6 * T_DCV, 1)
        assert st.y[0, packing.X_V] < 0
        assert st.aux[0, packing.A_ROUTE] == before
        # 1.4 t_dcv after the crossing.  (The timer credits whole steps, steps are at most
        # t_dcv / 4, so the switch time is t_dcv to within a quarter of it.)
        integrator.simulate(st, prm, inp, 0.8 * T_DCV, 1)
        assert st.aux[0, packing.A_ROUTE] == after


def test_dcv_delay_irrelevant_without_zero_crossing():
    """The thesis's 0.15 + 0.1 sin never reverses the spool, so the DCV never switches."""
    outs = []
    for t_dcv in (0.0, T_DCV):
        prm = packing.pack_params(1, config="new", x0=0.379, p_r=0.1, t_dcv=t_dcv)
        inp = signals.pack_input(1, kind="sine", v_off=0.15, v_amp=0.1, w=0.5)
        out, st = run(prm, inp, equilibrium.equilibrium(prm, 0.15), 3 * 4 * np.pi, 200)
        assert (out[0, :, packing.X_V] > 0).all()
        assert st.aux[0, packing.A_ROUTE] == 1.0
        outs.append(out)
    assert np.abs(outs[0] - outs[1]).max() < 1e-9


# --------------------------------------------------------------------------- cavitation


@pytest.mark.parametrize(
    ("cfg", "x0", "p_r", "w", "t_dcv"),
    [
        ("conventional", 0.05, 0.1, 0.5, 0.0),
        ("conventional", 0.05, 0.1, 0.2, 0.0),
        ("new", 0.05, 0.1, 0.5, 0.0),
        ("new", 0.05, 0.1, 0.5, T_DCV),
        ("new", 0.379, 0.0, 0.2, 0.0),
    ],
)
def test_cavitation_floor(cfg, x0, p_r, w, t_dcv):
    """cavitation=True, square +-1 reversals: no pressure below vacuum P_CAV (1e-9), and
    none stuck there.

    Each reversal makes the motor pump the former supply chamber; the cavitation
    model must stop the falling pressure at P_CAV.  The conventional runs and the
    new config at x0 = 0.379 do reach the floor (within 1e-4), so the clamp is
    exercised; at x0 = 0.05 the new config never goes below 0 (recorded too).
    Pressures above supply (pumping against the inertia) are bounded by 1.3 here.
    """
    prm = packing.pack_params(1, config=cfg, x0=x0, p_r=p_r, t_dcv=t_dcv, cavitation=True)
    inp = signals.pack_input(1, kind="square", v_off=0.0, v_amp=1.0, w=w)
    out, _st = run(prm, inp, equilibrium.equilibrium(prm, 0.0), 60.0, 6000)
    p = out[0, :, packing.P1 : packing.P2 + 1]
    assert np.isfinite(out).all()
    assert p.min() >= packing.P_CAV - 1e-9, p.min() - packing.P_CAV
    if cfg == "conventional" or x0 > 0.1:
        assert p.min() < packing.P_CAV + 1e-4  # the clamp was engaged
    else:
        assert p.min() > -1e-9  # relief + tiny orifice: never below tank pressure
    assert p.max() < 1.3
    # After cavitating the pressure recovers (not stuck at the floor).
    assert p[-1000:].max() > 0.5


def test_cavitation_floor_large_orifice_default_tolerance():
    """New config, x0 = 2, square +-1 at w = 1.5: the falling rate near vacuum has a time
    constant ~1e-3 t*; at default tolerances a DP5 step overshot the floor by 3.65e-6
    until the core projected accepted states back onto it."""
    prm = packing.pack_params(1, config="new", x0=2.0, p_r=0.0, cavitation=True)
    inp = signals.pack_input(1, kind="square", v_off=0.0, v_amp=1.0, w=1.5)
    out, _ = run(prm, inp, equilibrium.equilibrium(prm, 0.0), 60.0, 6000)
    assert out[0, :, packing.P1 : packing.P2 + 1].min() >= packing.P_CAV - 1e-9


def test_cavitation_floor_large_orifice_tight_tolerance():
    """The same run at rtol 1e-9 respects the floor: the overshoot is integration error."""
    prm = packing.pack_params(1, config="new", x0=2.0, p_r=0.0, cavitation=True)
    inp = signals.pack_input(1, kind="square", v_off=0.0, v_amp=1.0, w=1.5)
    out, _ = run(prm, inp, equilibrium.equilibrium(prm, 0.0), 60.0, 6000, rtol=1e-9, atol=1e-11)
    p = out[0, :, packing.P1 : packing.P2 + 1]
    assert p.min() >= packing.P_CAV - 1e-9
    assert p.min() < packing.P_CAV + 1e-4


def test_cavitation_off_by_default_and_exactly_off():
    """The default is the thesis's equations: no floor column set, and the rates below
    tank pressure are the unscaled formulas of the module docstring, computed here
    independently of rhs_core (new config, route +1, so q1 = sqrt2 x_v s(1 - p1),
    q2 = sqrt2 x0 s(max(p2 - p_r, 0)))."""
    assert packing.pack_params(1)[0, packing.P_CAVITATION] == 0.0
    pp = PlantParams()
    rng = np.random.default_rng(3)
    y = np.column_stack(
        [
            rng.uniform(0.05, 0.3, 50),
            rng.uniform(-0.6, -0.001, 50),
            rng.uniform(-0.3, 0.6, 50),
            rng.uniform(-0.1, 0.5, 50),
        ]
    )
    x0, p_r, d = 0.513, 0.1, orifice.DELTA
    inp = signals.pack_input(50, kind="const", v_off=0.2, v_amp=0.0)

    def s(dp):
        return dp / (dp * dp + d * d) ** 0.25

    q1 = np.sqrt(2) * y[:, 0] * s(1 - y[:, 1])
    q2 = np.sqrt(2) * x0 * s(np.maximum(y[:, 2] - p_r, 0.0))
    leak = pp.c_im * (y[:, 1] - y[:, 2])
    dp1 = 0.5 * (pp.alpha * (q1 - y[:, 3]) - leak - pp.c_em * y[:, 1])
    dp2 = 0.5 * (pp.alpha * (y[:, 3] - q2) + leak - pp.c_em * y[:, 2])
    route = np.ones(50)
    thesis = equations.rhs_batch(
        np.zeros(50), y, packing.pack_params(50, x0=x0, p_r=p_r), inp, route
    )
    np.testing.assert_allclose(thesis[:, packing.P1], dp1, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(thesis[:, packing.P2], dp2, rtol=1e-12, atol=1e-14)
    floored = equations.rhs_batch(
        np.zeros(50), y, packing.pack_params(50, x0=x0, p_r=p_r, cavitation=True), inp, route
    )
    # The floor scales falling rates below tank pressure (and only those).
    below_falling = (y[:, 1] < 0) & (dp1 < 0)
    assert below_falling.sum() > 10
    assert np.all(np.abs(floored[below_falling, packing.P1]) < np.abs(dp1[below_falling]))
    np.testing.assert_array_equal(
        floored[~below_falling, packing.P1], thesis[~below_falling, packing.P1]
    )


@pytest.mark.parametrize("bad", [1, 0.0, "yes", None, np.array([1.0])])
def test_cavitation_must_be_bool(bad):
    with pytest.raises(ValueError, match="cavitation must be a bool"):
        packing.pack_params(1, cavitation=bad)


def test_thesis_model_goes_below_tank_pressure_where_the_floor_holds_vacuum():
    """The same square reversals as test_cavitation_floor without the floor: the pumped
    chamber sinks well below vacuum (measured -0.136 P_s, conventional, w 0.5), bounded by
    the energy argument of test_properties.py (|p| <= sqrt(2 + alpha^2 phi_max^2 / 2)),
    and recovers; the floored twin never passes -0.0147."""
    inp = signals.pack_input(1, kind="square", v_off=0.0, v_amp=1.0, w=0.5)
    lows = {}
    for cav in (False, True):
        prm = packing.pack_params(1, config="conventional", cavitation=cav)
        out, _ = run(prm, inp, equilibrium.equilibrium(prm, 0.0), 60.0, 6000)
        p = out[0, :, packing.P1 : packing.P2 + 1]
        bound = np.sqrt(
            2 + PlantParams().alpha ** 2 * np.abs(out[0, :, packing.PHI]).max() ** 2 / 2
        )
        assert np.isfinite(out).all()
        assert np.abs(p).max() <= bound
        assert p[-1000:].max() > 0.5
        lows[cav] = p.min()
    assert lows[True] >= packing.P_CAV - 1e-9
    assert lows[False] < -0.1, lows


# --------------------------------------------------------------------------- batching


@pytest.mark.parametrize("loop", [False, True])
@pytest.mark.parametrize("cavitation", [False, True])
@pytest.mark.parametrize("threads", [1, 2])
def test_batched_equals_one_by_one(threads, cavitation, loop):
    """Plants are independent: a mixed batch reproduces each plant integrated alone, bit
    for bit, with either model (with the vacuum floor, 37 of 130 plants differed by up to
    1.4e-4 before 0.2.1: the floor's division was turned into a reciprocal in one path).
    With ``loop``, every fifth plant closes the velocity loop (eq. 5.6, ``eps = 1``): a
    chunk that holds one applies the loop current in a pass of its own, and its
    open-loop plants must still round as they do alone.

    130 plants fill one chunk of 16 vectorised lanes (1 thread) or two of 8 (2
    threads), while a plant alone runs in the scalar remainder loop: each plant has its
    own step control,
    and with no reassociation allowed (``equations.FASTMATH``) a lane rounds exactly as a
    scalar does.  The single env and the vector env rely on this.
    """
    rng = np.random.default_rng(7)
    n = 130
    pp = PlantParams(
        alpha=rng.uniform(4, 12, n),
        gamma=rng.uniform(0.5, 1.5, n),
        c_im=rng.uniform(0, 0.15, n),
        t_l=rng.uniform(0, 0.1, n),
        tau_v=rng.uniform(0.3, 0.8, n),
    )
    cfg = np.where(np.arange(n) % 3 == 0, "conventional", "new")
    prm = packing.pack_params(
        n,
        pp,
        config=cfg,
        x0=rng.uniform(0.1, 1.5, n),
        p_r=rng.uniform(0, 0.5, n),
        t_dcv=np.where(np.arange(n) % 4 == 1, T_DCV, 0.0),
        cavitation=cavitation,
    )
    if loop:
        prm[::5, packing.P_EPS_INV] = packing.eps_inverse(1.0)
    kinds = np.resize([signals.SINE, signals.SQUARE, signals.CONST], n).astype(float)
    v_off = rng.uniform(-0.2, 0.2, n)
    inp = signals.pack_input(
        n,
        kind=kinds,
        v_off=v_off,
        v_amp=rng.uniform(0, 0.3, n),
        w=rng.uniform(0.1, 2.0, n),
        off_rate=rng.uniform(-0.01, 0.01, n),
    )
    y0 = equilibrium.equilibrium(prm, v_off)
    durations = rng.uniform(10, 30, n)
    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        batch, st = run(prm, inp, y0, durations, 50)
    finally:
        numba.set_num_threads(before)
    for k in range(n):
        alone, st_k = run(prm[k : k + 1], inp[k : k + 1], y0[k : k + 1], durations[k], 50)
        np.testing.assert_array_equal(batch[k], alone[0])
        np.testing.assert_array_equal(st.y[k], st_k.y[0])
        np.testing.assert_array_equal(st.aux[k], st_k.aux[0])
    np.testing.assert_allclose(st.t, durations)


def test_num_threads_caps_one_call_only():
    """``simulate(num_threads=k)`` splits the batch over ``k`` threads for that call
    (same bits for any ``k``), leaves numba's own setting as it was, and names the
    argument and its range when it is out of range."""
    n = 64
    rng = np.random.default_rng(3)
    prm = packing.pack_params(n, x0=rng.uniform(0.1, 1.5, n), p_r=rng.uniform(0, 0.5, n))
    inp = signals.pack_input(n, v_off=0.2, v_amp=0.1, w=rng.uniform(0.2, 1.0, n))
    y0 = equilibrium.equilibrium(prm, np.full(n, 0.2))
    before = numba.get_num_threads()
    outs = []
    for k in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        st = integrator.PlantState(y0)
        outs.append(
            integrator.simulate(st, prm, inp, 13.87, 16, rtol=1e-6, atol=1e-8, num_threads=k)
        )
        assert numba.get_num_threads() == before
    np.testing.assert_array_equal(outs[0], outs[-1])
    for bad in (0, numba.config.NUMBA_NUM_THREADS + 1, 1.5, True, "2"):
        st = integrator.PlantState(y0)
        with pytest.raises(ValueError, match=r"num_threads must be None or an int in \[1, "):
            integrator.simulate(st, prm, inp, 1.0, 4, num_threads=bad)
        np.testing.assert_array_equal(st.y, y0)


def test_command_phase_does_not_drift_over_long_runs():
    """The lanes carry sin(w t + phase) by angle addition; over 3,000 t* (about 33,000
    steps at w* 2.5) the spool still follows the exact lag of the exact command.

    ``x_v`` obeys ``dx_v/dt* = (i - x_v)/tau_v``, so once its transient has died out it
    is ``v_off + v_amp |G| sin(w t + phase - atan(w tau_v))``, ``|G| = 1/sqrt(1 + (w
    tau_v)**2)``.  A drift of the carried phase would grow linearly with time; the bound
    (2e-6; 5.6e-7 measured, the integrator's own error) holds at the end as at the start.
    """
    w, tau = 2.5, PlantParams().tau_v
    prm = packing.pack_params(2, config=["new", "conventional"])
    inp = signals.pack_input(2, kind="sine", v_off=0.15, v_amp=0.1, w=w, phase=0.4)
    out, _ = run(prm, inp, equilibrium.equilibrium(prm, 0.15), 3000.0, 3000)
    t = np.arange(1, 3001) * 1.0
    exact = 0.15 + 0.1 / np.hypot(1.0, w * tau) * np.sin(w * t + 0.4 - np.arctan(w * tau))
    settled = t > 50.0
    err = np.abs(out[:, settled, packing.X_V] - exact[settled])
    assert err.max() < 2e-6
    assert err[:, -500:].max() < 2e-6


def test_const_input_equals_step_of_v_off():
    """A const command is i = v_off; ramps of v_off are integrated exactly (no staircase)."""
    inp = signals.pack_input(1, kind="const", v_off=0.2, v_amp=0.0, off_rate=0.01, t_ref=5.0)
    t = np.array([[0.0, 5.0, 15.0]])
    np.testing.assert_allclose(signals.command_batch(t, inp), [[0.15, 0.2, 0.3]], atol=1e-15)


# --------------------------------------------------------------------------- failures


def _plants(n=2):
    prm = packing.pack_params(n, **CONFIGS["new"])
    inp = signals.pack_input(n, kind="sine", v_off=0.15, v_amp=0.1, w=0.5)
    return prm, inp, start(prm, 0.15)


@pytest.mark.parametrize("bad", ["prm_rows", "prm_cols", "inp_rows", "inp_cols"])
def test_simulate_rejects_bad_shapes(bad):
    prm, inp, st = _plants()
    if bad == "prm_rows":
        prm = prm[:1]
    elif bad == "prm_cols":
        prm = prm[:, :-1]
    elif bad == "inp_rows":
        inp = np.concatenate([inp, inp])
    else:
        inp = inp[:, :-1]
    with pytest.raises(ValueError, match="prm must be"):
        integrator.simulate(st, prm, inp, 1.0, 1)


@pytest.mark.parametrize("duration", [0.0, -1.0, np.nan, np.inf, [1.0, 0.0]])
def test_simulate_rejects_bad_duration(duration):
    prm, inp, st = _plants()
    y = st.y.copy()
    with pytest.raises(ValueError, match="duration"):
        integrator.simulate(st, prm, inp, duration, 1)
    np.testing.assert_array_equal(st.y, y)


def test_simulate_rejects_bad_samples_and_state():
    prm, inp, st = _plants()
    with pytest.raises(ValueError, match="n_samples"):
        integrator.simulate(st, prm, inp, 1.0, 0)
    with pytest.raises(ValueError, match="shape"):
        integrator.PlantState(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="y"):
        integrator.PlantState([[0.0, np.nan, 0.0, 0.0]])


def test_simulate_reports_step_statistics():
    """``stats`` receives per plant (code, accepted, rejected): a stiffer plant (larger
    x0, the return chamber relaxing faster) takes more steps; a wrong array is refused."""
    prm = packing.pack_params(2, config="new", x0=[0.2, 1.5], p_r=0.25)
    inp = signals.pack_input(2, kind="sine", v_off=0.2, v_amp=0.1, w=0.5)
    st = integrator.PlantState(equilibrium.equilibrium(prm, 0.2))
    stats = np.full((2, 3), -1, dtype=np.int64)
    integrator.simulate(st, prm, inp, 13.87, 16, stats=stats)
    assert (stats[:, 0] == integrator.FAIL_OK).all()
    assert (stats[:, 2] >= 0).all()
    assert 13.87 / 0.5 <= stats[0, 1] < stats[1, 1]  # hmax 0.5 bounds the count below
    with pytest.raises(ValueError, match="stats"):
        integrator.simulate(st, prm, inp, 1.0, 2, stats=np.zeros((2, 3)))


def test_integration_error_leaves_state_unchanged():
    """An impossible tolerance collapses the step: IntegrationError, state untouched."""
    prm, inp, st = _plants()
    before = st.copy()
    with pytest.raises(integrator.IntegrationError, match=r"plants \[0, 1\]"):
        # rtol below double precision's epsilon: no step can meet it.
        integrator.simulate(st, prm, inp, 10.0, 5, rtol=1e-18, atol=1e-30)
    np.testing.assert_array_equal(st.y, before.y)
    np.testing.assert_array_equal(st.t, before.t)
    np.testing.assert_array_equal(st.aux, before.aux)


def test_integration_error_names_only_failing_plant():
    """A non-finite parameter row (bypassing pack_params) fails only that plant."""
    prm, inp, st = _plants(3)
    prm[1, packing.P_ALPHA] = np.nan
    before = st.copy()
    with pytest.raises(integrator.IntegrationError, match=r"plants \[1\]"):
        integrator.simulate(st, prm, inp, 5.0, 1)
    np.testing.assert_array_equal(st.y, before.y)
    np.testing.assert_array_equal(st.t, before.t)
