"""The chapter-7 operating zone: the thesis's master-graph findings, and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from servo_env import zone as zmod
from servo_env.params import PlantParams
from servo_env.zone import find_zone, parse_range

P_R = parse_range("0:0.45:0.05")


@pytest.fixture(scope="module")
def zones():
    base = dict(v_off=0.15, v_amp=0.1, t_l=0.058)
    cases = {"std": {}, "off10": {"v_off": 0.10}, "off20": {"v_off": 0.20},
             "load2": {"t_l": 0.116}, "load4": {"t_l": 0.232}}
    return {k: find_zone(**{**base, **kw}, p_r=P_R) for k, kw in cases.items()}


def _arr(v):
    return np.array([np.nan if x is None else x for x in v], dtype=float)


def test_parse_range_includes_stop():
    assert len(P_R) == 10 and P_R[0] == 0.0 and P_R[-1] == pytest.approx(0.45)
    with pytest.raises(ValueError, match="step"):
        parse_range("0:0.4:-0.1")


def test_desirable_tuning_inside_and_four_turns_outside(zones):
    """5 turns / 100 psi (x0 0.379, p_r 0.1) is in the zone; 4 turns (0.294) below it."""
    z = zones["std"]
    k = z.p_r.index(0.1)
    assert z.lower[k] < 0.379 < z.upper[k]
    assert z.lower[k] > 0.294


def test_six_turns_sits_at_the_upper_boundary(zones):
    """The thesis reads 6 turns (0.513) at 100 psi as peaking too high; the model puts the
    upper boundary at x0 = 0.521, so 0.513 is inside by 0.025 dB of peak (P 0.278 vs
    P_c 0.303 dB).  Pinned here, with the disagreement reported: the boundary lies within
    2 % of 6 turns, well inside the thesis's plot-reading resolution, and a margin of
    0.025 dB is what a 4 % smaller P_c would erase."""
    z = zones["std"]
    up = z.upper[z.p_r.index(0.1)]
    assert up == pytest.approx(0.521, abs=0.01)
    assert abs(up - 0.513) / 0.513 < 0.03


def test_master_graph_shape(zones):
    """Lower boundary rises with p_r; an upper boundary disappears (curves converge) before
    the zone itself ends; at high p_r there is no zone."""
    z = zones["std"]
    lo, up = _arr(z.lower), _arr(z.upper)
    ex = np.array(z.exists)
    assert ex[:3].all() and not ex[-1]
    have = np.isfinite(lo)
    assert np.all(np.diff(lo[have]) > 0)
    # Some p_r has a lower boundary but no upper one (peak never reaches P_c).
    assert np.any(np.isfinite(lo) & ~np.isfinite(up))
    # w_d* along the lower boundary rises with p_r (the thesis lists 0.4-0.5).
    wl = _arr(z.w_d_lower)[have]
    assert np.all(np.diff(wl) > -0.01)


def _max_pr(z):
    return max(p for p, e in zip(z.p_r, z.exists, strict=True) if e)


def _width(z, p_r=0.1):
    k = z.p_r.index(p_r)
    up = z.upper[k] if z.upper[k] is not None else z.x0_range[1]
    return np.log(up / z.lower[k])


def test_larger_offset_shrinks_zone_and_moves_it_to_lower_pr(zones):
    """Thesis conclusion: larger offset relative to amplitude -> smaller zone at lower p_r."""
    assert _width(zones["off10"]) > _width(zones["std"]) > _width(zones["off20"])
    assert _max_pr(zones["off10"]) > _max_pr(zones["std"])
    assert _max_pr(zones["off20"]) <= _max_pr(zones["std"])


def test_larger_load_shrinks_zone_and_moves_it_to_lower_pr(zones):
    """Thesis conclusion: load factor doubled and quadrupled -> smaller zone at lower p_r."""
    assert _width(zones["std"]) > _width(zones["load2"]) > _width(zones["load4"])
    assert _max_pr(zones["load4"]) < _max_pr(zones["std"])


def test_zone_margin_sign_matches_boundaries(zones):
    """The margin of a tuning is positive exactly between the boundaries."""
    z = zones["std"]
    k = z.p_r.index(0.1)
    pp = PlantParams()
    ref = zmod.conventional(pp)
    x = np.array([0.8 * z.lower[k], 1.1 * z.lower[k], 0.95 * z.upper[k], 1.1 * z.upper[k]])
    m = zmod.zone_margin(zmod.evaluate(pp, "new", x, 0.1), ref)
    assert list(m > 0) == [False, True, True, False]


def test_cli_writes_json_and_plot(tmp_path):
    js, png = tmp_path / "zone.json", tmp_path / "zone.png"
    assert zmod.main(["--v-off", "0.15", "--v-amp", "0.1", "--t-l", "0.058", "--p-r",
                      "0:0.1:0.05", "--json", str(js), "--plot", str(png)]) == 0
    data = json.loads(js.read_text())
    for key in ("conventional", "p_r", "lower", "upper", "w_d_lower", "w_d_upper"):
        assert key in data
    assert set(data["conventional"]) >= {"gain_db", "peak_db", "w_peak"}
    assert len(data["p_r"]) == 3 and png.stat().st_size > 10_000


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="v_amp"):
        find_zone(v_amp=0.0)
    with pytest.raises(ValueError, match="p_r"):
        find_zone(p_r=[0.1, 1.2])
    with pytest.raises(ValueError, match="x0_range"):
        find_zone(x0_range=(0.5, 0.1))
