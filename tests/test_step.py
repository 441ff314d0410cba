"""Step and square-wave responses: the metrics against closed forms, the plant's trends."""

import numpy as np
import pytest
from scipy.optimize import brentq

from servo_env.analysis.step import (
    speed_reference,
    square_response,
    step_metrics,
    step_response,
)
from servo_env.model.equilibrium import static_speed
from servo_env.model.packing import pack_params

ZETA, WN = 0.3, 1.0
WD = WN * np.sqrt(1 - ZETA**2)


def second_order(t):
    """Unit step response of ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``."""
    a = ZETA * WN
    return 1 - np.exp(-a * t) * (np.cos(WD * t) + a / WD * np.sin(WD * t))


def test_metrics_of_a_second_order_step_match_its_closed_forms():
    t = np.linspace(0, 40, 801)  # 20 samples per unit, as the analyses sample
    r = second_order(t)[None]
    m = step_metrics(t, 0.1 + 0.2 * r, np.array([0.1]), np.array([0.3]), np.array([0.3]))
    # Overshoot exp(-pi zeta / sqrt(1 - zeta^2)), at the peak time pi / wd.
    over = 100 * np.exp(-np.pi * ZETA / np.sqrt(1 - ZETA**2))
    assert m["overshoot"][0] == pytest.approx(over, abs=0.02)
    assert m["peak_time"][0] == pytest.approx(np.pi / WD, abs=0.05)
    assert m["w_d"][0] == pytest.approx(WD, rel=0.02)
    # Rise time and settling time from the closed form's own roots.
    t10 = brentq(lambda x: second_order(x) - 0.1, 0, np.pi / WD)
    t90 = brentq(lambda x: second_order(x) - 0.9, 0, np.pi / WD)
    assert m["rise_time"][0] == pytest.approx(t90 - t10, abs=0.01)
    dense = np.linspace(0, 40, 400_001)
    out = np.abs(second_order(dense) - 1) > 0.02
    assert m["settling_2"][0] == pytest.approx(dense[np.flatnonzero(out)[-1]], abs=0.02)
    assert m["settled_2"][0]
    assert m["error_ss"][0] == 0.0


def test_unsettled_record_reports_inf_and_flag_and_a_null_step_is_refused():
    t = np.linspace(0, 5, 101)
    m = step_metrics(t, second_order(t)[None], np.zeros(1), np.ones(1), np.ones(1))
    assert m["settling_2"][0] == np.inf
    assert not m["settled_2"][0]
    with pytest.raises(ValueError, match="step"):
        step_metrics(t, np.ones((1, 101)), np.ones(1), np.ones(1), np.ones(1))


@pytest.mark.parametrize("eps", [None, 1.0])
def test_step_ends_at_the_equilibrium_and_starts_at_rest(eps):
    prm = pack_params(3, config=["conventional", "new", "new"], x0=[1, 0.379, 0.513], eps=eps)
    s = step_response(prm, 0.05, 0.25, duration=60.0)
    assert np.all(s.metrics["settled_2"])
    np.testing.assert_allclose(s.phi[:, 0], static_speed(prm, 0.05), atol=1e-12)
    np.testing.assert_allclose(s.phi[:, -1], static_speed(prm, 0.25), atol=2e-4)
    np.testing.assert_allclose(s.metrics["phi_ss"], static_speed(prm, 0.25))
    np.testing.assert_allclose(
        s.metrics["error_ss"], speed_reference(prm, 0.25) - s.metrics["phi_ss"]
    )


def test_new_configuration_rings_slower_and_overshoots_less_open_loop():
    # Chapter 8: its damped natural frequency is about 1/sqrt2 of the conventional's;
    # section 5: lower peak.  Open loop, the thesis's input levels (0.05 -> 0.25).
    prm = pack_params(2, config=["conventional", "new"], x0=0.379, p_r=0.1)
    m = step_response(prm, 0.05, 0.25).metrics
    ratio = m["w_d"][1] / m["w_d"][0]
    assert 0.6 < ratio < 0.85
    assert m["overshoot"][1] < m["overshoot"][0]


def test_closing_the_loop_speeds_the_response_and_cuts_the_error():
    cfg = ["conventional", "new"]
    m_open = step_response(pack_params(2, config=cfg, x0=0.379)).metrics
    m_loop = step_response(pack_params(2, config=cfg, x0=0.379, eps=1.0)).metrics
    m_loose = step_response(pack_params(2, config=cfg, x0=0.379, eps=2.0)).metrics
    assert np.all(m_loop["rise_time"] < m_open["rise_time"])
    assert np.all(m_loop["w_d"] > m_open["w_d"])
    # The speed error is eps i (eq. 5.6): half the eps, about half the error.
    ratio = m_loop["error_ss"] / m_loose["error_ss"]
    assert np.all((ratio > 0.45) & (ratio < 0.6))


def test_square_wave_of_long_period_repeats_the_step():
    prm = pack_params(2, config=["conventional", "new"], x0=0.379, eps=1.0)
    sq = square_response(prm, 0.15, 0.1, w=0.05, cycles=2).metrics
    st = step_response(prm, 0.05, 0.25).metrics
    for key in ("overshoot", "rise_time", "settling_5"):
        np.testing.assert_allclose(sq[key], st[key], rtol=0.02, atol=0.05)
    assert sq["phi_ss"] == pytest.approx(st["phi_ss"])


def test_a_tight_loop_hunts_at_low_speed():
    # At eps 0.5 the loop is unstable near v = 0.05 (its linearisation has growth
    # +0.06 there): left at that level after a square wave's fall, the speed does not
    # come to rest but hunts through zero, so the next edge starts from elsewhere.
    prm = pack_params(1, config="conventional", eps=0.5)
    sq = square_response(prm, 0.15, 0.1, w=0.05, cycles=2)
    assert abs(sq.phi_0[0] - static_speed(prm, 0.05)[0]) > 0.02


def test_bad_arguments_are_named():
    prm = pack_params(1)
    with pytest.raises(ValueError, match="v_to"):
        step_response(prm, 0.05, np.nan)
    with pytest.raises(ValueError, match="duration"):
        step_response(prm, duration=0.0)
    with pytest.raises(ValueError, match="cycles"):
        square_response(prm, cycles=0)
    with pytest.raises(ValueError, match="w"):
        square_response(prm, w=20.0)


def test_step_cli_writes_metrics_and_figure(tmp_path, capsys):
    import json

    from servo_env.cli import step as cli

    out = tmp_path / "s.json"
    png = tmp_path / "s.png"
    args = ["--curve", "conventional", "--curve", "new:0.379:0.1", "--eps", "1"]
    assert cli.main([*args, "--json", str(out), "--png", str(png)]) == 0
    data = json.loads(out.read_text())
    assert [c["config"] for c in data["curves"]] == ["conventional", "new"]
    assert data["curves"][1]["model"]["eps"] == 1.0
    assert png.stat().st_size > 10_000
    with pytest.raises(SystemExit):
        cli.main(["--eps", "0.01"])
    assert "eps must be in [0.05, 1000]" in capsys.readouterr().err


def test_closed_loop_bode_has_a_bandwidth_and_rings_faster():
    from servo_env.analysis.bode import bode
    from servo_env.model.options import ModelOptions

    w = np.geomspace(0.1, 5, 24)
    curves = [("conventional", 1.0, 0.0), ("new", 0.379, 0.1)]
    shut = bode(curves, w, model=ModelOptions(eps=1.0))
    free = bode(curves, w)
    for a, b in zip(shut, free, strict=True):
        assert "bandwidth_w" not in b
        assert 1.0 < a["bandwidth_w"] < 3.0
        assert a["w_peak"] > b["w_peak"] * 1.2
        # The loop trades the valve's open-loop droop for gain: |G| closer to 0 dB.
        assert abs(a["steady_state_gain_db"]) < abs(b["steady_state_gain_db"])
