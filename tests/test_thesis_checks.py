"""The thesis's reported results (chapters 5-7), checked on the default model.

The default plant is the thesis's equations (no pressure floor).  The thesis's
numbers are read off plots, so each check asserts the thesis's value with a
tolerance of the plot's reading resolution (stated per test) or, where the thesis
states only a direction, the direction.  Where the model still differs from a
reading, the test pins what the model does and its docstring gives the size of the
difference and what the ablation says moves it (``python -m servo_env.analysis.ablation``;
README, "Where the model and the thesis differ").  Input 0.15 + 0.1 sin unless
stated.

One batched ``resonance.resonance`` call (module fixture) serves every test.
"""

from __future__ import annotations

import numpy as np
import pytest

from servo_env.analysis import frequency, resonance
from servo_env.model import packing

X0_SERIES = np.array([0.166, 0.294, 0.379, 0.513, 0.920])  # 2, 4, 5, 6, 8 turns
PR_SERIES = np.array([0.1, 0.2, 0.3, 0.4])  # 100 ... 400 psi
OFF_SERIES = np.array([0.10, 0.15, 0.20, 0.25])
SMALL = 0.01  # small-signal amplitude


@pytest.fixture(scope="module")
def curves():
    """Gain, peak and w_peak of every plant the checks need, in one batch."""
    rows = []  # (key, prm row, v_off, v_amp)

    def add(key, v_off=0.15, v_amp=0.1, **kw):
        rows.append((key, packing.pack_params(1, **kw), v_off, v_amp))

    for vo in OFF_SERIES:
        add(("conv", vo), v_off=vo, config="conventional")
    for x0 in X0_SERIES:
        add(("x0", x0), config="new", x0=x0, p_r=0.1)
    for pr in PR_SERIES[1:]:
        add(("pr", pr), config="new", x0=0.513, p_r=pr)
    add(("conv_small",), v_amp=SMALL, config="conventional")
    for x0 in X0_SERIES:
        add(("x0_small", x0), v_amp=SMALL, config="new", x0=x0, p_r=0.1)
    prm = np.concatenate([r[1] for r in rows])
    v_off = np.array([r[2] for r in rows])
    v_amp = np.array([r[3] for r in rows])
    res = resonance.resonance(prm, v_off, v_amp)
    gain = frequency.steady_state_gain_db(prm, v_off, v_amp)
    out = {}
    for k, (key, *_) in enumerate(rows):
        out[key] = {
            "gain": gain[k],
            "peak": res.peak_db[k],
            "w": res.w_peak[k],
            "resonant": bool(res.resonant[k]),
        }
    out[("pr", 0.1)] = out[("x0", 0.513)]
    assert all(v["resonant"] for v in out.values())  # every peak is interior to the grid
    return out


def series(curves, name, keys):
    return np.array([[curves[(name, k)][f] for k in keys] for f in ("gain", "peak", "w")])


@pytest.fixture(scope="module")
def phases():
    """First-harmonic phase (deg, negative = lag) at w* = 0.2 and 0.5 along both series."""
    prm = np.concatenate(
        [
            packing.pack_params(len(X0_SERIES), config="new", x0=X0_SERIES, p_r=0.1),
            packing.pack_params(len(PR_SERIES), config="new", x0=0.513, p_r=PR_SERIES),
        ]
    )
    n = len(prm)
    d = frequency.sine_dwell(np.concatenate([prm, prm]), np.repeat([0.2, 0.5], n))
    assert d.converged.all()
    ph = d.phase_deg.reshape(2, n)
    k = len(X0_SERIES)
    return {"x0": {0.2: ph[0, :k], 0.5: ph[1, :k]}, "pr": {0.2: ph[0, k:], 0.5: ph[1, k:]}}


# --------------------------------------------------------------------------- conventional


def test_conventional_resonance(curves):
    """Thesis: conventional resonance near w* = 0.7 at 0.15 + 0.1 sin (model 0.695)."""
    assert curves[("conv", 0.15)]["w"] == pytest.approx(0.70, abs=0.03)


def test_conventional_offset_raises_damping(curves):
    """Thesis: raising v_off 0.10 -> 0.25 lowers the steady-state gain, raises damping
    (peak above gain shrinks) and lowers the resonance "slightly".

    The directions hold.  The model's resonance falls 0.79 -> 0.45 (pinned below),
    more than "slightly"; by 0.25 the peak is only 0.14 dB above the gain, so its
    frequency is ill-defined there (the curve is nearly flat).  No modelling choice
    moves this: the conventional circuit never goes below tank pressure at these inputs
    (the floor leaves it unchanged to 0.001 dB) and its flows never reverse.
    """
    gain, peak, w = series(curves, "conv", OFF_SERIES)
    assert np.all(np.diff(gain) < 0), gain
    assert np.all(np.diff(w) < 0), w
    assert np.all(np.diff(peak - gain) < 0), peak - gain
    np.testing.assert_allclose(w, [0.790, 0.695, 0.594, 0.452], atol=0.03)
    np.testing.assert_allclose(peak - gain, [2.87, 1.90, 0.85, 0.14], atol=0.1)


# --------------------------------------------------------------------------- new, x0 series


def test_new_x0_series_moves_up_and_converges(curves):
    """Thesis: p_r = 0.1, x0 0.166 -> 0.920: curves move up and converge, higher gain.

    Gain and peak rise monotonically; the gain step between successive tunings shrinks
    (3.5, 0.9, 0.7, 0.7 dB, though the x0 steps grow), i.e. the curves converge.
    """
    gain, peak, _ = series(curves, "x0", X0_SERIES)
    assert np.all(np.diff(gain) > 0), gain
    assert np.all(np.diff(peak) > 0), peak
    steps = np.diff(gain)
    assert np.all(np.diff(steps) < 0), steps
    # Per unit x0 the convergence is stronger still.
    assert np.all(np.diff(steps / np.diff(X0_SERIES)) < 0)


def test_new_x0_series_more_phase_lag(curves, phases):
    """Thesis: more phase lag as x0 grows.  At w* = 0.5 the lag grows monotonically
    (49 -> 63 deg).  (Far below resonance, w* = 0.2, the phase hardly depends on x0
    beyond 4 turns: within 0.4 deg.)
    """
    lag = -phases["x0"][0.5]
    assert np.all(np.diff(lag) > 0), lag
    assert lag[-1] - lag[0] > 10.0
    assert np.ptp(phases["x0"][0.2][1:]) < 0.5


def test_new_small_x0_much_diminished(curves):
    """Thesis: at x0 = 0.166 the amplitude is much diminished (model: 4.3 dB below in
    gain, 5.6 dB in peak)."""
    assert curves[("x0", 0.166)]["gain"] < curves[("conv", 0.15)]["gain"] - 3.0
    assert curves[("x0", 0.166)]["peak"] < curves[("conv", 0.15)]["peak"] - 3.0


# --------------------------------------------------------------------------- new, p_r series


def test_new_back_pressure_moves_down(curves):
    """Thesis: x0 = 0.513, p_r 0.1 -> 0.4: curves move down evenly (lower gain and peak)."""
    gain, peak, _ = series(curves, "pr", PR_SERIES)
    assert np.all(np.diff(gain) < 0), gain
    assert np.all(np.diff(peak) < 0), peak
    # "Evenly": successive gain steps within a factor of 1.5 of each other (0.66-0.91 dB).
    steps = -np.diff(gain)
    assert steps.max() / steps.min() < 1.5, steps


def test_new_back_pressure_phase(phases):
    """Thesis: raising p_r gives "slightly less phase lag".  The model disagrees in sign.

    At w* = 0.2 the lag *grows* with p_r, slightly: 19.5, 19.9, 20.5, 21.3 deg; at
    w* = 0.5 too: 62.5, 63.6, 64.9, 66.4 deg.  The ablation does not move the sign:
    with the vacuum floor the 0.2 values are the same to 0.01 deg (the floor never
    engages at p_r >= 0.3 and barely at 0.1-0.2) and halving delta moves them < 0.05 deg.
    The spread is "slight" either way (< 4 deg).  Pinned (0.5 deg).
    """
    lag02 = -phases["pr"][0.2]
    lag05 = -phases["pr"][0.5]
    assert np.all(np.diff(lag02) > 0), lag02
    assert np.all(np.diff(lag05) > 0), lag05
    np.testing.assert_allclose(lag02, [19.46, 19.93, 20.53, 21.28], atol=0.5)
    np.testing.assert_allclose(lag05, [62.50, 63.58, 64.85, 66.36], atol=0.5)
    assert np.ptp(lag02) < 4.0
    assert np.ptp(lag05) < 4.0


# --------------------------------------------------------------------------- operating zone


def test_five_turns_in_zone_four_turns_out(curves):
    """Thesis: about 5 turns at 100 psi is desirable -- higher steady-state gain and lower
    peak than the conventional at once; 4 turns is too small (gain below conventional).
    """
    conv = curves[("conv", 0.15)]
    five = curves[("x0", 0.379)]
    four = curves[("x0", 0.294)]
    assert five["gain"] > conv["gain"]
    assert five["peak"] < conv["peak"]
    assert four["gain"] < conv["gain"]


def test_six_turns_peaks_too_high(curves):
    """Thesis: 6 turns (x0 0.513) at 100 psi "peaks too high" against the conventional.

    Model: 6 turns peaks 0.49 dB above the conventional (0.794 vs 0.303 dB) while its
    gain is higher (-0.71 vs -1.60 dB): outside the zone on the peak side.  5 turns
    peaks below (-0.12 dB), 8 turns further above (1.65 dB).  (With the optional
    vacuum floor 6 turns peaks at 0.278 dB, just below: the floor is what put it
    inside.)  Conventional peak 0.303 dB pinned +- 0.02 dB (the atlas's accuracy).
    """
    conv = curves[("conv", 0.15)]
    six = curves[("x0", 0.513)]
    assert conv["peak"] == pytest.approx(0.303, abs=0.02)
    assert six["peak"] > conv["peak"] + 0.25
    assert six["gain"] > conv["gain"]
    assert (
        curves[("x0", 0.379)]["peak"] < conv["peak"] < six["peak"] < curves[("x0", 0.920)]["peak"]
    )


# --------------------------------------------------------------------------- resonance


def test_new_resonance_small_signal_matches_thesis(curves):
    """Thesis: new-config resonance about 1/sqrt(2) of the conventional's, the linear
    analysis's result.  At small signal (v_amp = 0.01) the model gives 0.51-0.54 against
    the conventional's 0.79 (ratio 0.64-0.68); at the thesis's large signal, 0.45-0.48
    against 0.695 (previous test).  Checked: w_peak in [0.44, 0.56], ratio 0.707 +- 0.08,
    rising with x0.
    """
    w_conv = curves[("conv_small",)]["w"]
    assert w_conv == pytest.approx(0.79, abs=0.03)
    w = np.array([curves[("x0_small", x0)]["w"] for x0 in X0_SERIES[2:]])
    assert np.all((w > 0.44) & (w < 0.56)), w
    np.testing.assert_allclose(w / w_conv, 1 / np.sqrt(2), atol=0.08)
    assert np.all(np.diff(w) > 0)  # "rising slightly with x0"


def test_new_resonance_large_signal_matches_thesis(curves):
    """Thesis (fig. 5.3): resonance w* 0.45-0.50 for x0 0.379-0.920 at 0.15 + 0.1 sin,
    rising slightly with x0; at small x0 the peak is flat and its frequency ill-defined.
    The rig (figs. 6.2-6.3) measured about 10 Hz, w* ~0.45, "very close to the simulated
    values".  Model: 0.450, 0.467, 0.480 -- in the band (+- 0.01 for the reading) and
    rising.  The new configuration resonates at 0.65-0.69 of the conventional's 0.695
    (the thesis: "about 1/sqrt(2) lower").  (With the optional vacuum floor the same
    tunings resonate at 0.34-0.31: the floor clips the inlet chamber's dip below tank
    pressure, and the braking torque with it.)
    """
    _, _, w = series(curves, "x0", X0_SERIES)
    w_in = w[2:]  # 5, 6, 8 turns
    assert np.all((w_in > 0.45 - 0.01) & (w_in < 0.50 + 0.01)), w_in
    assert np.all(np.diff(w_in) > 0), w_in
    # "About" 1/sqrt(2): within 0.07 of it.
    np.testing.assert_allclose(w_in / curves[("conv", 0.15)]["w"], 1 / np.sqrt(2), atol=0.07)
    # 2 and 4 turns: the peak is flat (< 1.1 dB above the gain), its frequency 0.43-0.45.
    gain, peak, _ = series(curves, "x0", X0_SERIES[:2])
    assert np.all(peak - gain < 1.1)


def test_new_resonance_back_pressure_matches_thesis(curves):
    """Thesis: resonance 0.4-0.5 along p_r 0.1 -> 0.4 at x0 0.513.  Model: 0.467, 0.450,
    0.431, 0.408, all inside the band (+- 0.01 for the reading), falling slightly.
    """
    _, _, w = series(curves, "pr", PR_SERIES)
    assert np.all((w > 0.40 - 0.01) & (w < 0.50 + 0.01)), w


# --------------------------------------------------------------------------- the dwell itself


PLANTS = [
    {"config": "conventional"},
    {"config": "new", "x0": 0.166, "p_r": 0.1},
    {"config": "new", "x0": 0.379, "p_r": 0.1},
    {"config": "new", "x0": 0.92, "p_r": 0.1},
    {"config": "new", "x0": 0.513, "p_r": 0.4},
]


def _prm(specs):
    return np.concatenate([packing.pack_params(1, **s) for s in specs])


def test_low_frequency_dwell_equals_static_gain():
    """A dwell at w* = 0.01 is quasi-static: within 0.05 dB of the static-characteristic gain
    (measured <= 0.001 dB).  This is what justifies computing the gain statically.
    """
    prm = _prm(PLANTS)
    d = frequency.sine_dwell(prm, 0.01)
    assert d.converged.all()
    np.testing.assert_allclose(d.ar_db, frequency.steady_state_gain_db(prm), atol=0.05)


def test_peak_to_peak_and_first_harmonic_agree():
    """Conventional at w* = 0.5: the thesis's peak-to-peak AR and the first-harmonic gain
    agree within 0.3 dB (measured 0.23 dB, THD ~15 %), so the thesis's measure is close to
    a linear gain there; the first-harmonic gain is the smaller one (harmonics add to p-p).
    """
    d = frequency.sine_dwell(_prm(PLANTS[:1]), 0.5)
    assert abs(d.ar_db[0] - d.gain1_db[0]) < 0.3
    assert d.ar_db[0] > d.gain1_db[0]
    assert d.thd[0] < 0.25


def test_dwell_converges_over_band():
    """The steady-cycle detector converges for every plant over w* 0.05 ... 3, within the
    cycle budget, and the response rolls off above resonance (AR(3) < AR(0.05) - 10 dB).
    """
    w = np.geomspace(0.05, 3.0, 10)
    prm = _prm(PLANTS)
    rows = np.repeat(np.arange(len(prm)), len(w))
    d = frequency.sine_dwell(prm[rows], np.tile(w, len(prm)))
    assert d.converged.all()
    assert np.isfinite(d.ar_db).all()
    ar = d.ar_db.reshape(len(prm), len(w))
    assert np.all(ar[:, -1] < ar[:, 0] - 10.0)
    # Phase lag grows with frequency (minimum-phase-like), per plant.
    ph = d.phase_deg.reshape(len(prm), len(w))
    assert np.all(np.diff(np.unwrap(np.radians(ph), axis=1), axis=1) < 0)
