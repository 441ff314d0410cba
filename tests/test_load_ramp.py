"""The torque balance with a ramping load: exact on its model, and what it fixes on the env."""

import numpy as np
import pytest

from agents.baselines.controllers import ZoneAdaptiveController
from agents.baselines.torque_balance import torque_balance
from agents.benchmark.rollout import make_eval_env, run_policy
from servo_env.scenarios.scenario import Scenario

ALPHA, H = 0.8, 0.0125


def synthetic(gamma, t_l0, rate, h=H, n=64):
    """``p1 - p2`` that makes ``phi`` obey the torque balance with a ramping load, exactly.

    ``phi`` a sine on a mean speed; ``p1 - p2 = alpha phi' + gamma phi + t_l0 + rate t``,
    split evenly between the chambers; the derivative analytic, so only the trapezoids'
    error (second order in ``h``) is left.
    """
    t = np.arange(n) * h
    w = 2.0
    phi = 0.3 + 0.1 * np.sin(w * t)
    dphi = 0.1 * w * np.cos(w * t)
    dp = ALPHA * dphi + gamma * phi + t_l0 + rate * t
    return phi[None], (0.5 + 0.5 * dp)[None], (0.5 - 0.5 * dp)[None], t


def test_the_ramp_fit_recovers_damping_load_and_rate_to_second_order():
    """Errors under 1e-4 at the env's spacing, and 4x smaller at half of it (trapezoids)."""
    errs = []
    for h, n in ((H, 64), (H / 2, 128)):  # the same 0.8 t* window
        phi, p1, p2, t = synthetic(gamma=0.9, t_l0=0.05, rate=0.08, h=h, n=n)
        tb = torque_balance(phi, p1, p2, h, ALPHA, 1e-12, ramp=True)
        # t_l is the ramp's value at the window's last sample
        e = [tb["gamma"][0] - 0.9, tb["t_l_rate"][0] - 0.08, tb["t_l"][0] - 0.05 - 0.08 * t[-1]]
        errs.append(np.abs(e))
    assert np.all(errs[0] < 1e-4)
    assert np.all(errs[1] < errs[0] / 3.5)


def test_a_constant_load_fit_of_a_ramp_lags_and_moves_the_damping():
    """Without the ramp the load comes out near the window's middle and ``gamma`` is off."""
    phi, p1, p2, t = synthetic(gamma=0.9, t_l0=0.05, rate=0.08)
    tb = torque_balance(phi, p1, p2, H, ALPHA, 1e-12)
    np.testing.assert_array_equal(tb["t_l_rate"], 0.0)
    assert abs(tb["t_l"][0] - (0.05 + 0.08 * t[-1])) > 0.01
    assert abs(tb["gamma"][0] - 0.9) > 1e-3


def test_on_a_held_load_the_ramp_fit_finds_no_rate():
    phi, p1, p2, _ = synthetic(gamma=1.1, t_l0=0.12, rate=0.0)
    flat = torque_balance(phi, p1, p2, H, ALPHA, 1e-12)
    ramp = torque_balance(phi, p1, p2, H, ALPHA, 1e-12, ramp=True)
    assert abs(ramp["t_l_rate"][0]) < 1e-4
    for tb in (flat, ramp):  # both to the trapezoids' error
        assert tb["gamma"][0] == pytest.approx(1.1, abs=2e-4)
        assert tb["t_l"][0] == pytest.approx(0.12, abs=2e-4)


def test_the_torch_path_agrees_with_numpy():
    torch = pytest.importorskip("torch")
    phi, p1, p2, _ = synthetic(gamma=0.9, t_l0=0.05, rate=0.08)
    ref = torque_balance(phi, p1, p2, H, ALPHA, 1e-12, ramp=True)
    tt = [torch.tensor(a, dtype=torch.float64) for a in (phi, p1, p2)]
    out = torque_balance(*tt, H, ALPHA, 1e-12, ramp=True)
    for k in ("gamma", "t_l", "t_l_rate"):
        np.testing.assert_allclose(out[k].numpy(), ref[k], rtol=1e-9, atol=1e-12)


def load_ramps():
    """The load ramps between breakpoints over a held sine input and oil."""
    return Scenario(
        duration=20.0,
        times=(0.0, 8.0),
        v_off=(0.2, 0.2),
        v_off_rate=(0.0, 0.0),
        v_amp=(0.1, 0.1),
        v_amp_rate=(0.0, 0.0),
        t_l=(0.04, 0.2),
        t_l_rate=(0.015, -0.012),
        temp_times=(0.0,),
        temp_values=(45.0,),
        waveform="sine",
        w=0.4,
    )


def test_on_a_ramping_load_the_ramp_names_load_and_oil_the_env_scores():
    """zone-adaptive-cd on :func:`load_ramps`, with and without the ramp (fit on in both).

    The env scores the tuning at the interval the action runs over; a constant-load
    window names the load half a window back and pushes the ramp into the damping.
    """
    err = {}
    for ramp in (False, True):
        venv = make_eval_env([load_ramps()], 200)
        ctrl = ZoneAdaptiveController(venv, restart=True, input_fit=True, load_ramp=ramp)
        rec = run_policy(ctrl, venv, 200)
        err[ramp] = {
            q: np.nanmean(np.abs(rec[f"est_{q}"] - rec[q])[:, 4:]) for q in ("t_l", "temperature")
        }
    assert err[True]["t_l"] < 0.5 * err[False]["t_l"]
    assert err[True]["temperature"] < 0.5 * err[False]["temperature"]


def test_the_identifier_refuses_a_non_bool_ramp():
    from agents.baselines.identification import ConditionIdentifier
    from servo_env.envs.interface import ObservationLayout

    with pytest.raises(ValueError, match="load_ramp must be True or False"):
        ConditionIdentifier(1, ObservationLayout(16), 0.1, load_ramp=1)


def test_settled_steps_split_by_whether_the_load_moves():
    """The trial's split: steps more than 5 after a start or jump, load moving or held."""
    from agents.benchmark.identification_trial import settled_by_load

    steps = 30
    t_l = np.full((1, steps), 0.1)
    t_l[0, 12:20] = 0.1 + 0.001 * np.arange(1, 9)  # a ramp: moves by less than a jump
    t_l[0, 20:] = t_l[0, 19]
    rec = {
        "t_l": t_l,
        "est_t_l": t_l + 0.01,
        "v_off": np.full((1, steps), 0.2),
        "v_amp": np.full((1, steps), 0.1),
        "in_zone": (np.arange(steps) % 2 == 0)[None].astype(float),
    }
    out = settled_by_load(rec)
    # settled: k = 6 .. 29; moving: 12 .. 19, the step after a ramp's last one holds
    assert out["load_moves"]["steps"] == 8
    assert out["load_holds"]["steps"] == 24 - 8
    assert out["load_moves"]["time_in_zone_pct"] == pytest.approx(50.0)
    assert out["load_moves"]["t_l_error"] == pytest.approx(0.01)
