"""The one-period-map steady state (``servo_env.analysis.periodic``) against today's sine dwell."""

from __future__ import annotations

import numpy as np
import pytest

from servo_env.analysis import frequency, periodic, resonance
from servo_env.model.oil import params_at_temperature
from servo_env.model.packing import pack_params
from servo_env.model.params import PlantParams


def _spread(n, cavitation, seed):
    """Random tunings and conditions over the atlas's domain, a fifth conventional."""
    rng = np.random.default_rng(seed)
    v_off = rng.uniform(0.10, 0.30, n)
    v_amp = v_off * rng.uniform(0.25, 0.70, n)
    pp = params_at_temperature(
        rng.uniform(30, 60, n), PlantParams().replace(t_l=rng.uniform(0, 0.232, n))
    )
    conv = rng.uniform(size=n) < 0.2
    prm = pack_params(
        n,
        pp,
        config=np.where(conv, "conventional", "new"),
        x0=np.where(conv, 1.0, np.exp(rng.uniform(np.log(0.05), np.log(1.5), n))),
        p_r=np.where(conv, 0.0, rng.uniform(0, 0.5, n)),
        cavitation=cavitation,
    )
    w = np.exp(rng.uniform(np.log(0.12), np.log(2.0), n))
    return prm, w, v_off, v_amp


@pytest.mark.parametrize("cavitation", [False, True])
def test_periodic_dwell_matches_sine_dwell(cavitation):
    """Cold and warm-started (from an orbit 0.165 off in log w, the grid's step) the
    amplitude ratio agrees with today's dwell within 0.001 dB; both configurations."""
    prm, w, v_off, v_amp = _spread(96, cavitation, 11)
    ref = frequency.sine_dwell(prm, w, v_off, v_amp)
    cold, _ = periodic.periodic_dwell(prm, w, v_off, v_amp)
    _, orbit = periodic.periodic_dwell(prm, w * np.exp(0.165), v_off, v_amp)
    warm, _ = periodic.periodic_dwell(prm, w, v_off, v_amp, orbit)
    for d in (cold, warm):
        assert d.converged.all()
        assert np.abs(d.ar_db - ref.ar_db).max() <= 1e-3
        assert np.abs(d.phase_deg - ref.phase_deg).max() <= 0.05
    assert warm.cycles.mean() < cold.cycles.mean()


def test_periodic_resonance_matches_dwell_at_interior_points():
    """Inside the domain the climbed and the swept peak agree with the dwell's (whose own
    error against a dense search is up to 0.0023 dB): measured max 0.0049 dB (one kinked
    peak), 90th percentile 0.0008 dB."""
    prm, _, v_off, v_amp = _spread(64, False, 3)
    ref = resonance.resonance(prm, v_off, v_amp, method="dwell")
    for search in ("sweep", "climb"):
        r = periodic.resonance(prm, v_off, v_amp, search=search)
        res = ref.resonant
        assert np.array_equal(r.resonant, res)
        err = np.abs(r.peak_db - ref.peak_db)[res]
        assert err.max() <= 6e-3
        assert np.percentile(err, 90) <= 1e-3
        np.testing.assert_allclose(r.w_peak[res], ref.w_peak[res], rtol=0.03)


@pytest.mark.parametrize("search", ["sweep", "climb"])
def test_periodic_resonance_batch_independent(search):
    """A plant's peak is the same bits alone as inside a mixed batch (both configurations,
    both models)."""
    prm, _, v_off, v_amp = _spread(24, False, 5)
    prm[::3] = _spread(24, True, 5)[0][::3]
    batch = periodic.resonance(prm, v_off, v_amp, search=search)
    for k in (0, 7, 13, 23):
        alone = periodic.resonance(prm[k : k + 1], v_off[k], v_amp[k], search=search)
        assert alone.peak_db[0] == batch.peak_db[k]
        assert alone.w_peak[0] == batch.w_peak[k]


def test_method_is_validated():
    prm = pack_params(1)
    with pytest.raises(ValueError, match="method"):
        resonance.resonance(prm, method="shooting")
