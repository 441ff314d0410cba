"""The input's sine fit: exact on the env's waveform, refused where it does not hold."""

import numpy as np
import pytest

from agents.baselines.controllers import ZoneAdaptiveController
from agents.baselines.input_fit import SineFit
from agents.benchmark.rollout import make_eval_env, run_policy
from servo_env.model.signals import command_batch, pack_input
from servo_env.scenarios.scenario import Scenario

M, DT = 16, 13.869458695417164  # the default env's samples per interval and dt*
H = DT / M


def window(n_int, *, w, kind="sine", v_off=0.15, v_amp=0.1, off_rate=0.0, amp_rate=0.0):
    """``n_int`` intervals of the env's command, sampled as the observation holds it,
    and the input's true offset and amplitude in the middle of the interval to come."""
    t = (np.arange(1, n_int * M + 1) * H)[None, :]
    inp = pack_input(
        1, kind=kind, v_off=v_off, v_amp=v_amp, w=w, phase=0.7, off_rate=off_rate,
        amp_rate=amp_rate,
    )  # fmt: skip
    y = command_batch(t, inp)
    t_mid = t[0, -1] + 0.5 * DT
    return y, v_off + off_rate * t_mid, v_amp + amp_rate * t_mid


@pytest.mark.parametrize("w", [0.2, 0.45, 0.97])
@pytest.mark.parametrize("n_int", [2, 4])
def test_a_ramping_sine_is_read_at_the_coming_interval(w, n_int):
    # ramps of 0.0135 per 0.1 s step: the scenarios' steepest
    y, off, amp = window(n_int, w=w, off_rate=0.0135 / DT, amp_rate=-0.006 / DT)
    fit = SineFit(H, M).fit(y, np.ones_like(y, dtype=bool))
    assert fit["ok"][0]
    assert fit["w"][0] == pytest.approx(w, rel=1e-5)
    # the envelope misses by up to the ramp over the window; the fit by rounding only
    assert abs(fit["v_off"][0] - off) < 1e-6
    assert abs(fit["v_amp"][0] - amp) < 1e-6
    env_off = 0.5 * (y.max() + y.min())
    assert abs(env_off - off) > 10 * abs(fit["v_off"][0] - off)


def test_the_last_frequency_found_starts_the_next_search():
    y, off, _ = window(4, w=0.6)
    ones = np.ones_like(y, dtype=bool)
    cold = SineFit(H, M).fit(y, ones)
    warm = SineFit(H, M).fit(y, ones, w_hint=np.array([0.61]))
    assert warm["ok"][0]
    assert abs(warm["v_off"][0] - off) < 1e-6
    assert warm["w"][0] == pytest.approx(cold["w"][0], rel=1e-6)
    # a wrong hint falls back to the whole grid
    lost = SineFit(H, M).fit(y, ones, w_hint=np.array([2.5]))
    assert lost["ok"][0]
    assert lost["w"][0] == pytest.approx(0.6, rel=1e-5)


def test_where_no_sine_holds_it_says_so():
    sq, _, _ = window(4, w=0.5, kind="square")
    fit = SineFit(H, M).fit(sq, np.ones_like(sq, dtype=bool))
    assert not fit["ok"][0]
    assert np.isnan(fit["v_off"][0])
    assert fit["rms"][0] > 1e-3
    # a frequency outside the searched range
    y, _, _ = window(4, w=0.5)
    fit = SineFit(H, M, w_range=(1.0, 3.0)).fit(y, np.ones_like(y, dtype=bool))
    assert not fit["ok"][0]


def test_under_two_intervals_nothing_is_fitted():
    y, _, _ = window(4, w=0.5)
    valid = np.zeros_like(y, dtype=bool)
    valid[:, -(2 * M - 1) :] = True  # one sample short of two intervals
    fit = SineFit(H, M).fit(y, valid)
    assert not fit["ok"][0]
    assert np.isnan(fit["v_amp"][0])
    valid[:, -2 * M :] = True
    assert SineFit(H, M).fit(y, valid)["ok"][0]


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"h": 0.0}, "h"),
        ({"h": float("nan")}, "h"),
        ({"h": True}, "h"),
        ({"w_range": "ab"}, "w_range"),
        ({"m": 0}, "m"),
        ({"m": 2.5}, "m"),
        ({"w_range": (0.5, 0.1)}, "w_range"),
        ({"w_range": (0.0, 1.0)}, "w_range"),
        ({"tol": 0}, "tol"),
    ],
)
def test_bad_arguments_are_refused_by_name(kw, name):
    args = {"h": H, "m": M, **kw}
    with pytest.raises(ValueError, match=f"^{name} must"):
        SineFit(**args)


def ramps():
    """The input ramps between breakpoints; load and oil hold."""
    return Scenario(
        duration=20.0,
        times=(0.0, 3.0, 6.0),
        v_off=(0.14, 0.23, 0.17),
        v_off_rate=(0.03, -0.02, 0.0),
        v_amp=(0.07, 0.115, 0.10),
        v_amp_rate=(0.015, -0.005, -0.002),
        t_l=(0.06, 0.06, 0.06),
        t_l_rate=(0.0, 0.0, 0.0),
        temp_times=(0.0,),
        temp_values=(45.0,),
        waveform="sine",
        w=0.4,
    )


def test_on_ramps_the_fit_names_the_input_the_env_scores():
    errs = {}
    for fit in (False, True):
        venv = make_eval_env([ramps()], 200)
        rec = run_policy(ZoneAdaptiveController(venv, restart=True, input_fit=fit), venv, 200)
        err = {q: np.abs(rec[f"est_{q}"] - rec[q])[:, 4:] for q in ("v_off", "v_amp")}
        errs[fit] = {q: np.nanmean(e) for q, e in err.items()}
    # the envelope lags the ramp by half its window; the fit errs only at the breakpoints
    assert errs[True]["v_off"] < 0.25 * errs[False]["v_off"]
    assert errs[True]["v_amp"] < 0.25 * errs[False]["v_amp"]


def test_the_benchmarks_identifying_tuners_fit_the_input():
    from agents.benchmark.policy_specs import make_policy

    venv = make_eval_env([ramps()], 10)
    for name, fit in (("zone-adaptive", False), ("zone-mpc", True)):
        pol = make_policy(name, venv)
        run_policy(pol, venv, 2)
        assert (pol._ident.sine is not None) is fit, name
        assert pol._ident.load_ramp is fit, name  # and let the load ramp (test_load_ramp.py)


def test_the_trial_record_agrees_with_the_benchmark_snapshot():
    """docs/data/identification_trials.json's "ramp" rows are the benchmark's identifying tuners.

    Both are ``make run``'s 48 test episodes; the trial was run once, so its rows carry
    the snapshot's tolerance for these BLAS-sensitive tuners
    (``tests/test_benchmark_snapshot.py``): 3 % of each interval.
    """
    import csv
    import json
    from pathlib import Path

    data = Path(__file__).resolve().parent.parent / "docs" / "data"
    trial = json.loads((data / "identification_trials.json").read_text())
    for setting, name in (("ideal", "results.csv"), ("realistic", "realistic_results.csv")):
        rows = {r["policy"]: r for r in csv.DictReader((data / name).open()) if r["group"] == "all"}
        for tuner in ("zone-mpc",):
            row, fit = rows[tuner], trial[setting][tuner]["ramp"]
            for metric in ("episode_reward", "time_in_zone_pct", "zone_margin_db"):
                tol = 0.03 * float(row[f"{metric}_ci95"]) + 1e-4
                assert abs(float(row[metric]) - fit[metric]) <= tol, (setting, tuner, metric)
