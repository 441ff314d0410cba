"""The velocity loop (eq. 5.6): open loop untouched, closed loop's current, fixed point."""

import numpy as np
import pytest
from scipy.optimize import root

from servo_env.model import equations
from servo_env.model.equilibrium import equilibrium
from servo_env.model.integrator import PlantState, simulate
from servo_env.model.options import ModelOptions
from servo_env.model.packing import EPS_MAX, EPS_MIN, N_PARAM, P_EPS_INV, PHI, X_V, pack_params
from servo_env.model.signals import pack_input

CONFIGS = ["conventional", "new", "new", "new"]
X0 = [1.0, 0.166, 0.379, 0.92]


def test_open_loop_is_the_default_and_adds_nothing():
    prm = pack_params(3)
    assert prm.shape == (3, N_PARAM)
    assert np.all(prm[:, P_EPS_INV] == 0.0)
    # The select returns the command itself, not (1 + 0) v - 0 phi recomputed.
    for v in (0.15, -0.3, 1.4, 5e-324):
        assert equations.loop_current(v, 0.7, 0.0) == v
    assert "eps" not in ModelOptions().as_dict()
    assert ModelOptions().pack_kwargs()["eps"] is None


def test_loop_current_is_eq_5_6_solved_for_i_and_limited():
    eps = 0.5
    v, phi = 0.2, 0.15
    i = equations.loop_current(v, phi, 1.0 / eps)
    assert i == pytest.approx((1 + 1 / eps) * v - phi / eps, rel=1e-15)
    # Eq. 5.6 holds: v = i / (1 + 1/eps) + phi / (1 + eps).
    assert i / (1 + 1 / eps) + phi / (1 + eps) == pytest.approx(v, rel=1e-14)
    assert equations.loop_current(0.9, 0.0, 1.0 / eps) == 1.0
    assert equations.loop_current(-0.9, 0.0, 1.0 / eps) == -1.0


@pytest.mark.parametrize("eps", [0.05, 0.25, 1.0, 4.0])
def test_closed_loop_equilibrium_is_a_fixed_point(eps):
    prm = pack_params(4, config=CONFIGS, x0=X0, p_r=0.1, eps=eps)
    v = np.array([0.15, 0.25, -0.2, 0.05])
    y = equilibrium(prm, v)
    inp = pack_input(4, kind="const", v_off=v, v_amp=0.0, w=0.0)
    r = equations.rhs_batch(np.zeros(4), y, prm, inp, np.where(y[:, X_V] >= 0, 1.0, -1.0))
    assert np.abs(r).max() < 1e-10
    # The spool sits at the loop's current.
    i = np.clip((1 + 1 / eps) * v - y[:, PHI] / eps, -1, 1)
    np.testing.assert_allclose(y[:, X_V], i, atol=1e-12)
    if eps >= 0.5:  # a stable loop (below: test_high_loop_gain_destabilises)
        # It stays there when integrated: the fixed point is the dynamics' own.
        st = PlantState(y.copy())
        simulate(st, prm, inp, 50.0, 1)
        np.testing.assert_allclose(st.y[:, PHI], y[:, PHI], atol=1e-7)


def test_high_loop_gain_destabilises_the_fixed_point():
    # Servovalve lag + hydraulic resonance is third order: past some loop gain 1/eps
    # the linearised loop has a right-half-plane pair, first for the conventional.
    from servo_env.analysis.periodic import linearise

    def growth(eps):
        prm = pack_params(2, config=["conventional", "new"], x0=0.379, p_r=0.1, eps=eps)
        return np.linalg.eigvals(linearise(prm, 0.15).a).real.max(axis=1)

    assert np.all(growth(1.0) < -0.1)
    assert np.all(growth(0.5) < -0.1)
    assert np.all(growth(0.05) > 0.1)
    # The open loop and a loose loop are stable (the thesis's runs).
    assert np.all(growth(EPS_MAX) < 0)


def test_closed_loop_equilibrium_matches_scipy_root_of_all_four_states():
    eps = 0.3
    prm = pack_params(4, config=CONFIGS, x0=X0, p_r=0.2, eps=eps)
    v = np.array([0.2, 0.1, 0.3, -0.15])
    y = equilibrium(prm, v)
    for k in range(4):
        inp = pack_input(1, kind="const", v_off=v[k], v_amp=0.0, w=0.0)

        def f(z, k=k, inp=inp):
            route = np.array([1.0 if z[0] >= 0 else -1.0])
            return equations.rhs_batch(np.zeros(1), z[None], prm[k : k + 1], inp, route)[0]

        # Started from the open-loop fixed point, not from our answer.
        start = equilibrium(pack_params(1, config=CONFIGS[k], x0=X0[k], p_r=0.2), v[k])[0]
        sol = root(f, start, tol=1e-12)
        assert np.abs(f(sol.x)).max() < 1e-12
        np.testing.assert_allclose(y[k], sol.x, atol=1e-9)


def test_loose_loop_tends_to_open_loop_and_tight_loop_to_unit_speed_gain():
    v = np.array([0.1, 0.25])
    cfg = ["conventional", "new"]
    open_phi = equilibrium(pack_params(2, config=cfg, x0=0.379), v)[:, PHI]
    loose = equilibrium(pack_params(2, config=cfg, x0=0.379, eps=EPS_MAX), v)[:, PHI]
    np.testing.assert_allclose(loose, open_phi, rtol=2e-3)

    # The speed error (1 + eps) v - phi is eps times the current (eq. 5.6), so it
    # falls with eps about in proportion: 10x the loop gain, < 1/5 of the error.
    def error(eps):
        y = equilibrium(pack_params(2, config=cfg, x0=0.379, eps=eps), v)
        e = (1 + eps) * v - y[:, PHI]
        np.testing.assert_allclose(e, eps * y[:, X_V], rtol=1e-9)
        return e

    assert np.all(error(EPS_MIN) < error(10 * EPS_MIN) / 5)


def test_saturated_amplifier_gives_the_open_loop_point_at_full_current():
    # v = 1.2 asks for more than I_max whatever the speed: i* = 1.
    prm = pack_params(1, config="new", x0=0.379, eps=0.1)
    y = equilibrium(prm, 1.2)
    full = equilibrium(pack_params(1, config="new", x0=0.379), 1.0)
    np.testing.assert_allclose(y, full, atol=1e-12)


@pytest.mark.parametrize("bad", [0.0, -1.0, EPS_MIN / 2, 2 * EPS_MAX, np.inf, np.nan])
def test_eps_out_of_range_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="eps"):
        pack_params(1, eps=bad)
    with pytest.raises(ValueError, match="eps"):
        ModelOptions(eps=bad)
    with pytest.raises(ValueError, match="eps"):
        ModelOptions(eps=True)


def test_options_round_trip_and_label():
    m = ModelOptions(eps=0.5)
    assert ModelOptions.from_dict(m.as_dict()) == m
    assert m.closed_loop
    assert not ModelOptions().closed_loop
    assert m.label() == "thesis, closed loop eps 0.5"
