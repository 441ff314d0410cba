"""Static equilibrium: against scipy, as a fixed point of the dynamics, and its trends."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import root

from servo_env.model import equations, equilibrium, integrator, packing, signals
from servo_env.model.params import PlantParams

TUNINGS = [(0.098, 0.0), (0.379, 0.1), (0.513, 0.4), (0.92, 0.1), (1.5, 0.0)]
COMMANDS = [-0.6, -0.15, -0.02, 0.05, 0.15, 0.25, 0.6, 1.0]
LOADS = [PlantParams(), PlantParams(t_l=0.116, gamma=1.5), PlantParams(alpha=4.0, c_im=0.2)]


def _cases():
    rows = []
    for pp, cfg, (x0, pr), i in itertools.product(
        LOADS, ("conventional", "new"), TUNINGS, COMMANDS
    ):
        if cfg == "conventional" and (x0, pr) != TUNINGS[0]:
            continue  # x0 and p_r do not enter the conventional plant
        rows.append((pp, cfg, x0, pr, i))
    return rows


CASES = _cases()


def _batch(cases):
    prm = np.concatenate(
        [packing.pack_params(1, pp, config=cfg, x0=x0, p_r=pr) for pp, cfg, x0, pr, _ in cases]
    )
    i = np.array([c[-1] for c in cases])
    return prm, i


def test_matches_scipy_root():
    """Batched damped Newton == scipy.optimize.root (hybr), plant by plant, to 1e-9.

    scipy solves the three pressure/speed equations of equations.rhs with x_v = i, from
    the same leak-free closed-form start; both must land on the same root.
    """
    prm, i = _batch(CASES)
    y = equilibrium.equilibrium(prm, i)
    inp = signals.pack_input(len(i), kind="const", v_off=i, v_amp=0.0)
    dy = np.empty(packing.N_STATE)
    worst = 0.0
    for k in range(len(i)):
        route = 1.0 if i[k] >= 0 else -1.0

        def f(z, k=k, route=route):
            equations.rhs(0.0, np.r_[i[k], z], prm[k], inp[k], route, dy)
            return dy[1:].copy()

        guess = equilibrium.closed_form_guess(prm[k : k + 1], i[k : k + 1])[0, 1:]
        sol = root(f, guess, method="hybr", tol=1e-13)
        assert np.abs(f(sol.x)).max() < 1e-12, (CASES[k], sol.message)
        worst = max(worst, np.abs(sol.x - y[k, 1:]).max())
        assert y[k, packing.X_V] == i[k]
    assert worst < 1e-9


def test_negative_command_mirrors_positive():
    """Both valves are symmetric: i -> -i swaps p1, p2 and reverses phi (same magnitude)."""
    prm, i = _batch([c for c in CASES if c[-1] > 0])
    yp = equilibrium.equilibrium(prm, i)
    ym = equilibrium.equilibrium(prm, -i)
    np.testing.assert_allclose(ym[:, packing.P1], yp[:, packing.P2], atol=1e-10)
    np.testing.assert_allclose(ym[:, packing.P2], yp[:, packing.P1], atol=1e-10)
    np.testing.assert_allclose(ym[:, packing.PHI], -yp[:, packing.PHI], atol=1e-10)


def test_fixed_point_of_dynamics():
    """Integrating from the equilibrium under the same constant command for t* = 50 stays put.

    50 t* is > 10 time constants of every mode here, so a wrong point would drift by
    O(0.01-0.1); the allowed 1e-6 is integrator noise (measured 1.4e-7).
    """
    prm, i = _batch(CASES)
    y = equilibrium.equilibrium(prm, i)
    inp = signals.pack_input(len(i), kind="const", v_off=i, v_amp=0.0)
    st = integrator.PlantState(y)
    out = integrator.simulate(st, prm, inp, 50.0, 10)
    assert np.abs(out - y[:, None, :]).max() < 1e-6


def test_residual_and_physical_range():
    """The solution zeroes equations.rhs to 1e-10 and lies in the physical range."""
    prm, i = _batch(CASES)
    y = equilibrium.equilibrium(prm, i)
    inp = signals.pack_input(len(i), kind="const", v_off=i, v_amp=0.0)
    r = equations.rhs_batch(np.zeros(len(i)), y, prm, inp, np.where(i >= 0, 1.0, -1.0))
    assert np.abs(r).max() < 1e-10
    p = y[:, packing.P1 : packing.P2 + 1]
    assert p.min() >= packing.P_CAV
    assert p.max() <= 1.0
    # The motor turns the way it is commanded, and no faster than the unloaded limit.
    assert np.all(np.sign(y[:, packing.PHI]) == np.sign(i))
    assert np.abs(y[:, packing.PHI]).max() < 1.0
    # New config, i > 0: the return chamber sits above the relief setting.
    new = prm[:, packing.P_CONFIG] == packing.NEW
    ret = np.where(i > 0, y[:, packing.P2], y[:, packing.P1])
    assert np.all(ret[new] >= prm[new, packing.P_PR])


def test_leak_free_closed_form():
    """Without leakage, at tiny delta and phi_eps, the Newton result is the closed form.

    The residual gap is the regularisations (delta/dp)**2 and exp(-phi/phi_eps).
    """
    pp = PlantParams(c_im=0.0, c_em=0.0)
    cases = [
        (pp, cfg, x0, pr, i) for _, cfg, x0, pr, i in CASES if abs(i) >= 0.05 and _ is LOADS[0]
    ]
    prm, i = _batch(cases)
    prm[:, packing.P_DELTA] = 1e-6
    prm[:, packing.P_PHI_EPS] = 1e-6
    y = equilibrium.equilibrium(prm, i)
    np.testing.assert_allclose(y, equilibrium.closed_form_guess(prm, i), atol=1e-6)


def test_rated_speed_scale():
    """Conventional, no leakage, no load torque, full opening: phi**2 + gamma phi = 1.

    (Two metering edges in series, each dropping phi**2 / 2 at x_v = 1.)
    """
    prm = packing.pack_params(1, PlantParams(c_im=0.0, c_em=0.0, t_l=0.0), config="conventional")
    g = prm[0, packing.P_GAMMA]
    phi = equilibrium.static_speed(prm, 1.0)[0]
    assert phi == pytest.approx((-g + np.sqrt(g * g + 4)) / 2, rel=1e-5)


# --------------------------------------------------------------------------- trends


def test_speed_increases_with_command():
    """The static characteristic is monotone in i (both configs, through i = 0)."""
    i = np.linspace(-1.0, 1.0, 81)
    for kw in ({"config": "conventional"}, {"config": "new", "x0": 0.379, "p_r": 0.1}):
        prm = packing.pack_params(len(i), **kw)
        phi = equilibrium.static_speed(prm, i)
        assert np.all(np.diff(phi) > 0), kw
        assert abs(phi[40]) < 1e-12  # i = 0: at rest


def test_new_speed_increases_with_x0():
    """A larger metering orifice drops less pressure on the return side: more speed."""
    x0 = np.geomspace(0.05, 2.0, 25)
    for i in (0.05, 0.15, 0.25, 0.6, -0.25):
        prm = packing.pack_params(len(x0), config="new", x0=x0, p_r=0.1)
        phi = np.abs(equilibrium.static_speed(prm, i))
        assert np.all(np.diff(phi) > 0), i
    # With x0 -> inf and p_r = 0 the return side drops nothing and only the supply edge
    # meters (phi**2 / (2 i**2) instead of the conventional phi**2 / i**2 of two edges in
    # series): the new plant is then faster than the conventional one.
    big = packing.pack_params(1, config="new", x0=50.0, p_r=0.0)
    conv = packing.pack_params(1, config="conventional")
    assert equilibrium.static_speed(big, 0.15)[0] > equilibrium.static_speed(conv, 0.15)[0]


def test_new_speed_decreases_with_back_pressure():
    """The relief valve's setting p_r is lost from the driving pressure: less speed."""
    pr = np.linspace(0.0, 0.6, 25)
    for i in (0.05, 0.15, 0.25, 0.6, -0.25):
        prm = packing.pack_params(len(pr), config="new", x0=0.513, p_r=pr)
        phi = np.abs(equilibrium.static_speed(prm, i))
        assert np.all(np.diff(phi) < 0), i


def test_validates_command():
    prm = packing.pack_params(1)
    with pytest.raises(ValueError, match=r"^i "):
        equilibrium.equilibrium(prm, np.nan)
    with pytest.raises(ValueError, match=r"^i "):
        equilibrium.equilibrium(prm, 2.0)


# --------------------------------------------------------------------------- known issues

# Two new-config plants from a random draw (rounded to 4 digits), both at i = 0.005.
# Each converges alone to |rhs| ~1e-15.  Batched, plant S's Newton iterate enters the
# cavitation zone (p < P_CAV), where equations.rhs clips the falling rate to exactly 0, so
# S's Jacobian gets a zero row; np.linalg.solve on the stacked Jacobians then raises
# for the whole batch and equilibrium._newton falls back to dx = -1e-2 r for *every*
# active plant.  G ends at |rhs| 3.4e-7 (accepted: the threshold is sqrt(tol) = 1e-6),
# 5e-6 away from its own equilibrium.  In a random 2,000-plant batch at i = 0.005, 524
# plants end this way and the call takes 4 s (a regular 20,000-plant batch: 0.2 s).
_S = packing.pack_params(
    1,
    PlantParams(alpha=10.35, gamma=1.325, c_im=0.2903, c_em=0.04617, t_l=0.272, tau_v=0.9973),
    config="new",
    x0=0.3253,
    p_r=0.2035,
)
_G = packing.pack_params(
    1,
    PlantParams(alpha=16.49, gamma=0.6672, c_im=0.1345, c_em=0.02889, t_l=0.1567, tau_v=0.4885),
    config="new",
    x0=0.4268,
    p_r=0.4049,
)


def test_known_issue_plants_converge_alone():
    for prm in (_S, _G):
        y = equilibrium.equilibrium(prm, 0.005)
        inp = signals.pack_input(1, kind="const", v_off=0.005, v_amp=0.0)
        assert np.abs(equations.rhs_batch(np.zeros(1), y, prm, inp, np.ones(1))).max() < 1e-12


def test_batch_does_not_couple_plants():
    """Batched equals one by one, bit for bit (plants are independent).

    The batch holds _S (whose singular Jacobian makes the stacked solve raise), _G, and
    40 random plants of the env's ranges near and away from the null region, some of
    which need the integrate-then-Newton fallback.  The env solves its resets in one
    batch and relies on this for an episode's start not to depend on its batch-mates.
    """
    rng = np.random.default_rng(3)
    n = 40
    pp = PlantParams(gamma=rng.uniform(0.6, 1.3, n), t_l=rng.uniform(0.0, 0.12, n))
    rand = packing.pack_params(
        n, pp, config="new", x0=rng.uniform(0.05, 1.5, n), p_r=rng.uniform(0.0, 0.5, n)
    )
    prm = np.concatenate([_S, _G, rand])
    i = np.concatenate([[0.005, 0.005], rng.choice([0.0, 0.004, 0.05, 0.3], n)])
    y = equilibrium.equilibrium(prm, i, on_failure="closed_form")
    for k in range(len(prm)):
        alone = equilibrium.equilibrium(prm[k : k + 1], i[k : k + 1], on_failure="closed_form")
        np.testing.assert_array_equal(y[k], alone[0])


def test_on_failure_closed_form_replaces_only_failing_plants():
    """A plant Newton cannot settle gets the closed form instead of raising, the others
    their own solution; a bad ``on_failure`` is a ValueError naming it."""
    # Conventional, alpha = 2, gamma = 1, c_im = 0.25, c_em = 0, t_l = 0.25 at i = 0:
    # without external leakage the pressure level is free, and Newton ends outside the
    # physical range (as measured; compare test_null_region_... above).
    bad = packing.pack_params(
        1, PlantParams(alpha=2.0, gamma=1.0, c_im=0.25, c_em=0.0, t_l=0.25), config="conventional"
    )
    with pytest.raises(RuntimeError):
        equilibrium.equilibrium(bad, 0.0)
    prm = np.concatenate([bad, _G])
    y = equilibrium.equilibrium(prm, [0.0, 0.005], on_failure="closed_form")
    np.testing.assert_array_equal(y[0], equilibrium.closed_form_guess(bad, np.zeros(1))[0])
    np.testing.assert_array_equal(y[1], equilibrium.equilibrium(_G, 0.005)[0])
    with pytest.raises(ValueError, match="on_failure"):
        equilibrium.equilibrium(_G, 0.005, on_failure="ignore")


def test_null_region_without_external_leakage_stays_physical():
    """Conventional default plant with c_em = 0 at i = 0: equilibrium() returns
    p1 = p2 = 897 P_s (no error).  Any point with p1 = p2 and phi = 0 is a fixed point
    there, but only [P_CAV, 1] is physical (the i -> 0+ limit is 0.5; at i = 1e-9 it
    returns 0.5).  Measured also: alpha = 2, gamma = 1, c_im = 0.25, t_l = 0.25 gives
    2.95e8 at i = 0 and -403 at i = 1e-12; with c_im = 0 too, RuntimeError.
    """
    prm = packing.pack_params(1, PlantParams(c_em=0.0), config="conventional")
    p = equilibrium.equilibrium(prm, 0.0)[0, packing.P1 : packing.P2 + 1]
    assert p.min() >= packing.P_CAV
    assert p.max() <= 1.0
