"""Parameters, calibrations, the oil model and argument validation.

Reference numbers are those of ``docs/model.md`` (Leung 1989, section 5.6 and appendix I.1).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from servo_env.analysis import frequency
from servo_env.model import oil, packing, signals
from servo_env.model.params import (
    PSI,
    PlantParams,
    RigParams,
    pr_to_psi,
    psi_to_pr,
    turns_to_x0,
    x0_to_turns,
)

PRINTED_PLANT = {"alpha": 8.30, "gamma": 0.942, "c_l": 0.08, "t_l": 0.058, "tau_v": 0.441}


def rel(a, b):
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------- rig scales


def test_rig_derived_scales_match_section_5_6():
    """omega_h, omega_max, Q_s and A_vmax recomputed from the rig's SI inputs.

    omega_h and omega_max are printed to 4 digits (138.7, 237.6): 0.1 %.  Q_s is
    printed as 6.7e-4 (6.66e-4 unrounded) and A_vmax as 1.235e-5, which docs/model.md
    notes the thesis's own inputs give as ~1.224e-5; we check the unrounded values.
    """
    r = RigParams()
    assert rel(r.omega_h, 138.7) < 1e-3
    assert rel(r.omega_h / (2 * math.pi), 22.07) < 1e-3  # the 22 Hz of the thesis
    assert rel(r.omega_max, 237.6) < 1e-3
    assert rel(r.Q_s, 6.66e-4) < 1e-3
    assert rel(r.A_vmax, 1.224e-5) < 1e-3
    # The printed 1.235e-5 is about 1 % above: the thesis's rounding, not ours.
    assert 0.005 < rel(1.235e-5, r.A_vmax) < 0.015


def test_rig_current_and_voltage_ratings():
    """I_max = A_vmax / (K_x K_v), V_imax = I_max / K_a.

    The thesis's 15.56 mA and 2.0 V follow from its printed A_vmax = 1.235e-5; from
    the unrounded A_vmax (1.224e-5) they are ~1 % lower.  Both readings are checked.
    """
    r = RigParams()
    assert r.I_max == pytest.approx(r.A_vmax / r.K_xK_v, rel=1e-12)
    assert r.V_imax == pytest.approx(r.I_max / r.K_a, rel=1e-12)
    assert rel(r.I_max, 15.56) < 0.015
    assert rel(r.V_imax, 2.0) < 0.015
    # With the printed area the printed rating is reproduced to 0.1 %.
    assert rel(1.235e-5 / r.K_xK_v, 15.56) < 1e-3
    assert rel(1.235e-5 / r.K_xK_v / r.K_a, 2.0) < 1e-3


def test_seconds_to_tstar():
    """8 ms of DCV delay is t* = 1.11 (plant.py docstring)."""
    assert RigParams().seconds_to_tstar(8e-3) == pytest.approx(1.11, abs=0.005)


def test_rig_to_plant_within_4_percent_of_printed():
    """docs/model.md: a conversion from the SI rig lands within about 4 % of the printed values."""
    conv = RigParams().to_plant()
    for name, printed in PRINTED_PLANT.items():
        assert rel(getattr(conv, name), printed) < 0.04, name
    # The thesis's own inputs give alpha ~8.22 and c_l ~0.077 (docs/model.md).
    assert conv.alpha == pytest.approx(8.22, abs=0.01)
    assert conv.c_l == pytest.approx(0.077, abs=0.001)
    # The leakage split follows the rig's C_im : C_em ratio in both.
    d = PlantParams()
    assert conv.c_im / conv.c_em == pytest.approx(d.c_im / d.c_em, rel=0.02)


def test_plant_defaults_are_printed_values():
    d = PlantParams()
    for name, printed in PRINTED_PLANT.items():
        assert getattr(d, name) == pytest.approx(printed, rel=1e-12), name
    assert d.c_im == pytest.approx(0.0762, abs=1e-4)
    assert d.c_em == pytest.approx(0.00755, abs=1e-5)


def test_to_plant_on_nominal_scales():
    """Passing the rig's own scales explicitly changes nothing; T_l overrides t_l."""
    r = RigParams()
    a = r.to_plant()
    b = r.to_plant(omega_h=r.omega_h, omega_max=r.omega_max, T_l=r.T_c)
    assert a == b
    c = r.to_plant(T_l=2 * r.T_c)
    assert c.t_l == pytest.approx(2 * a.t_l, rel=1e-12)


# --------------------------------------------------------------------------- calibrations


def test_turns_to_x0_calibration_points():
    """Appendix I.1: 5 turns -> 0.379, 8 -> 0.920 (and the other measured points)."""
    assert turns_to_x0(5) == pytest.approx(0.379, abs=1e-12)
    assert turns_to_x0(8) == pytest.approx(0.920, abs=1e-12)
    np.testing.assert_allclose(turns_to_x0([1, 2, 4, 6]), [0.098, 0.166, 0.294, 0.513], atol=1e-12)
    assert turns_to_x0(0) == 0.0
    # Monotone: more turns, more area.
    assert np.all(np.diff(turns_to_x0(np.linspace(0, 8, 81))) > 0)


def test_x0_to_turns_is_inverse():
    t = np.linspace(0, 8, 97)
    np.testing.assert_allclose(x0_to_turns(turns_to_x0(t)), t, atol=1e-12)
    assert x0_to_turns(0.513) == pytest.approx(6.0, abs=1e-12)


def test_turns_out_of_range_rejected():
    with pytest.raises(ValueError, match="turns"):
        turns_to_x0(9.0)
    with pytest.raises(ValueError, match="x0"):
        x0_to_turns(1.0)


def test_psi_to_pr():
    """100 psi at P_s = 1000 psi is p_r = 0.1; 400 psi is 0.4."""
    assert psi_to_pr(100) == pytest.approx(0.1, rel=1e-12)
    assert psi_to_pr(400) == pytest.approx(0.4, rel=1e-12)
    assert pr_to_psi(psi_to_pr(250.0)) == pytest.approx(250.0, rel=1e-12)
    assert RigParams().P_s == pytest.approx(1000 * PSI)


# --------------------------------------------------------------------------- oil


def test_viscosity_catalogue_points():
    """The Walther fit passes through its two ISO VG 46 catalogue points."""
    assert rel(float(oil.viscosity_cst(40.0)), 46.0) < 1e-9
    assert rel(float(oil.viscosity_cst(100.0)), 6.8) < 1e-9


def test_viscosity_decreases_with_temperature():
    T = np.linspace(*oil.T_RANGE, 121)
    nu = oil.viscosity_cst(T)
    assert np.all(np.diff(nu) < 0)
    # Steep: a factor of ~4 between 40 and 80 degC.  (oil.py's docstring says "~4" over
    # 20-80 degC; the fit gives 134 / 11.1 = 12 there -- a docstring slip, reported.)
    assert 3.5 < float(oil.viscosity_cst(40.0) / oil.viscosity_cst(80.0)) < 5.0
    # ASTM D341: log log (nu + 0.7) is exactly linear in log T_K.
    x = np.log10(T + 273.15)
    y = np.log10(np.log10(nu + 0.7))
    np.testing.assert_allclose(np.diff(y) / np.diff(x), (y[-1] - y[0]) / (x[-1] - x[0]), rtol=1e-8)
    with pytest.raises(ValueError, match="temperature"):
        oil.viscosity_cst(200.0)


def test_params_at_temperature():
    """Colder oil: more viscous damping (gamma up), less laminar leakage (c_im, c_em down)."""
    base = PlantParams()
    nominal = oil.params_at_temperature(oil.T_NOMINAL)
    for f in dataclasses.fields(PlantParams):
        assert float(getattr(nominal, f.name)) == pytest.approx(getattr(base, f.name), rel=1e-12)
    cold = oil.params_at_temperature(25.0)
    hot = oil.params_at_temperature(70.0)
    assert cold.gamma > base.gamma > hot.gamma
    assert cold.c_im < base.c_im < hot.c_im
    assert cold.c_em < base.c_em < hot.c_em
    # gamma * c_im is invariant (one scales with nu, the other with 1/nu).
    assert float(cold.gamma * cold.c_im) == pytest.approx(base.gamma * base.c_im, rel=1e-12)
    # Scales held nominal: alpha, t_l, tau_v unchanged.
    for name in ("alpha", "t_l", "tau_v"):
        assert getattr(cold, name) == getattr(base, name)
    # Array temperatures give one plant per element.
    arr = oil.params_at_temperature(np.array([25.0, 45.0, 70.0]))
    np.testing.assert_allclose(arr.gamma, [cold.gamma, base.gamma, hot.gamma], rtol=1e-12)


def test_rig_at_temperature_consistent_with_dimensionless():
    """Converting the drifted SI rig on nominal scales gives params_at_temperature."""
    r = RigParams()
    drifted = oil.rig_at_temperature(30.0, r).to_plant(
        omega_h=r.omega_h, omega_max=r.omega_max, T_l=r.T_c
    )
    direct = oil.params_at_temperature(30.0, r.to_plant())
    for name in ("gamma", "c_im", "c_em", "alpha", "t_l", "tau_v"):
        assert float(getattr(drifted, name)) == pytest.approx(
            float(getattr(direct, name)), rel=1e-12
        ), name


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("alpha", 0.0),
        ("alpha", -1.0),
        ("gamma", 0.0),
        ("gamma", -0.1),
        ("tau_v", 0.0),
        ("tau_v", -0.2),
        ("c_im", -1e-3),
        ("c_em", -1e-3),
        ("t_l", -0.01),
        ("t_l", 1.0),
    ],
)
def test_plant_params_out_of_range(field, value):
    with pytest.raises(ValueError, match=field):
        PlantParams(**{field: value})


@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(PlantParams)])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_plant_params_non_finite(field, value):
    with pytest.raises(ValueError, match=field):
        PlantParams(**{field: value})


def test_plant_params_array_fields_validated_elementwise():
    """An array field is rejected if any element is bad, and the message names it."""
    PlantParams(alpha=np.array([2.0, 8.3, 20.0]))  # valid
    with pytest.raises(ValueError, match="gamma"):
        PlantParams(gamma=np.array([0.9, 0.0]))
    with pytest.raises(ValueError, match="alpha"):
        PlantParams().replace(alpha=np.array([1.0, np.nan]))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"x0": 0.0}, "x0"),
        ({"x0": -0.1}, "x0"),
        ({"x0": math.nan}, "x0"),
        ({"p_r": -0.01}, "p_r"),
        ({"p_r": 1.0}, "p_r"),
        ({"p_r": math.nan}, "p_r"),
        ({"delta": 0.0}, "delta"),
        ({"phi_eps": 0.0}, "phi_eps"),
        ({"t_dcv": -1.0}, "t_dcv"),
        ({"p_cav": 0.0}, "p_cav"),
        ({"config": "other"}, "config"),
    ],
)
def test_pack_params_rejects(kwargs, name):
    with pytest.raises(ValueError, match=name):
        packing.pack_params(3, **kwargs)


def test_pack_params_broadcasts():
    prm = packing.pack_params(3, config=["conventional", "new", "new"], x0=[0.2, 0.3, 0.4])
    np.testing.assert_array_equal(prm[:, packing.P_CONFIG], [0, 1, 1])
    np.testing.assert_array_equal(prm[:, packing.P_X0], [0.2, 0.3, 0.4])
    assert prm.shape == (3, packing.N_PARAM)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"v_amp": -0.1}, "v_amp"),
        ({"v_amp": math.nan}, "v_amp"),
        ({"kind": "sine", "w": 0.0}, "w"),
        ({"kind": "sine", "w": -1.0}, "w"),
        ({"kind": "square", "w": 0.0}, "w"),
        ({"w": math.nan}, "w"),
        ({"v_off": math.nan}, "v_off"),
        ({"v_off": math.inf}, "v_off"),
        ({"phase": math.nan}, "phase"),
        ({"kind": "triangle"}, "kind"),
        ({"v_off": 1.0, "v_amp": 0.6}, "v_amp"),
    ],
)
def test_pack_input_rejects(kwargs, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        signals.pack_input(2, **kwargs)


def test_pack_input_const_accepts_zero_frequency():
    """w is irrelevant for a constant command, so w = 0 is allowed there."""
    inp = signals.pack_input(1, kind="const", v_off=0.2, v_amp=0.0, w=0.0)
    assert inp[0, signals.IN_KIND] == signals.CONST


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"w": 0.5, "v_amp": 0.0}, "v_amp"),
        ({"w": 0.5, "v_amp": -0.1}, "v_amp"),
        ({"w": 0.0}, "w"),
        ({"w": -0.5}, "w"),
        ({"w": math.nan}, "w"),
        ({"w": 0.5, "v_off": math.nan}, "v_off"),
    ],
)
def test_sine_dwell_rejects(kwargs, name):
    prm = packing.pack_params(1, config="conventional")
    with pytest.raises(ValueError, match=rf"^{name} "):
        frequency.sine_dwell(prm, **kwargs)
