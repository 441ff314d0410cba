"""The chapter-7 operating zone: the thesis's master-graph findings, and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from servo_env.analysis import zone as zmod
from servo_env.analysis.zone import find_zone
from servo_env.cli import zone as zone_cli
from servo_env.cli.zone import parse_range
from servo_env.model.params import PlantParams

P_R = parse_range("0:0.45:0.05")


@pytest.fixture(scope="module")
def zones():
    base = dict(v_off=0.15, v_amp=0.1, t_l=0.058)
    cases = {
        "std": {},
        "off10": {"v_off": 0.10},
        "off20": {"v_off": 0.20},
        "load2": {"t_l": 0.116},
        "load4": {"t_l": 0.232},
    }
    return {k: find_zone(**{**base, **kw}, p_r=P_R) for k, kw in cases.items()}


def _arr(v):
    return np.array([np.nan if x is None else x for x in v], dtype=float)


def test_parse_range_includes_stop():
    assert len(P_R) == 10
    assert P_R[0] == 0.0
    assert P_R[-1] == pytest.approx(0.45)
    with pytest.raises(ValueError, match="step"):
        parse_range("0:0.4:-0.1")


def test_desirable_tuning_inside_and_four_turns_outside(zones):
    """5 turns / 100 psi (x0 0.379, p_r 0.1) is in the zone; 4 turns (0.294) below it."""
    z = zones["std"]
    k = z.p_r.index(0.1)
    assert z.lower[k] < 0.379 < z.upper[k]
    assert z.lower[k] > 0.294


def test_six_turns_peaks_too_high(zones):
    """Thesis: 6 turns (0.513) at 100 psi "peaks too high": above the zone's upper
    boundary.  Model: upper boundary at x0 0.429, so 6 turns is 0.49 dB of peak outside
    (P 0.794 vs P_c 0.303 dB, tests/test_thesis_checks.py)."""
    z = zones["std"]
    assert z.upper[z.p_r.index(0.1)] < 0.513


# Fig. 7.1 read off the plot: boundaries at p_r 0.1, and w_d* along them.  The
# tolerances are the plot-reading resolution (the thesis's x0 axis is drawn in turns,
# ~0.025-0.035 of x0 per gridline there) and the thesis's own 0.47-0.48 +- 0.05.
FIG_7_1 = {"lower": (0.358, 0.025), "upper": (0.44, 0.035), "w_d": (0.47, 0.48, 0.05)}


def test_master_graph_matches_fig_7_1(zones):
    """Fig. 7.1 (0.15 + 0.1 sin, t_l 0.058): lower/upper boundary at p_r 0.1 near x0
    0.358/0.44 (model 0.359/0.429); no upper boundary at p_r 0.30 (the curves converge
    before the peak reaches P_c); no zone at 0.40; w_d* along both boundaries 0.47-0.48
    (model 0.440-0.459, within the 0.05 allowed)."""
    z = zones["std"]
    k = z.p_r.index(0.1)
    (lo, tlo), (up, tup) = FIG_7_1["lower"], FIG_7_1["upper"]
    assert z.lower[k] == pytest.approx(lo, abs=tlo)
    assert z.upper[k] == pytest.approx(up, abs=tup)
    k30, k40 = z.p_r.index(0.3), z.p_r.index(0.4)
    assert z.lower[k30] is not None
    assert z.upper[k30] is None
    assert z.exists[k30]
    assert not z.exists[k40]
    wlo, whi, tol = FIG_7_1["w_d"]
    w = np.concatenate([_arr(z.w_d_lower), _arr(z.w_d_upper)])
    w = w[np.isfinite(w)]
    assert w.size >= 10
    assert np.all((w > wlo - tol) & (w < whi + tol)), w


def test_load_variants_agree_at_zero_back_pressure_and_bend_up_faster(zones):
    """Figs. 7.6-7.7: with the load doubled and quadrupled the lower boundary starts where
    the nominal's does at p_r 0 (model 0.307, 0.307, 0.308: within 0.01) and rises
    faster with p_r (at p_r 0.25: 0.557, 0.617, 0.955)."""
    lows = {k: _arr(zones[k].lower) for k in ("std", "load2", "load4")}
    assert max(v[0] for v in lows.values()) - min(v[0] for v in lows.values()) < 0.01
    k = zones["std"].p_r.index(0.25)
    assert lows["std"][k] < lows["load2"][k] < lows["load4"][k]


def test_master_graph_shape(zones):
    """Lower boundary rises with p_r; an upper boundary disappears (curves converge) before
    the zone itself ends; at high p_r there is no zone."""
    z = zones["std"]
    lo, up = _arr(z.lower), _arr(z.upper)
    ex = np.array(z.exists)
    assert ex[:3].all()
    assert not ex[-1]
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


def test_cli_writes_only_what_it_is_asked(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert zone_cli.main(["--p-r", "0.1"]) == 0
    assert list(tmp_path.iterdir()) == []
    out = capsys.readouterr().out
    assert "model: thesis" in out
    assert "computed in" in out


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["--p-r", "0:0.4:1e-9"], "at most 10000"),
        (["--p-r", "0:0.4:0"], "step > 0"),
        (["--p-r", "0.4:0:0.1"], "stop >= start"),
        (["--p-r", "a,b"], "numbers"),
        (["--p-r", "0:nan:0.1"], "finite"),
        (["--x0-range", "0.1"], "x0-range"),
        (["--v-amp", "0"], "v_amp"),
    ],
)
def test_cli_refuses_bad_grids_with_usage_error(args, msg, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        zone_cli.main([*args, "--json", str(tmp_path / "z.json")])
    assert e.value.code == 2
    assert msg in capsys.readouterr().err
    assert not (tmp_path / "z.json").exists()


def test_cli_refuses_unwritable_output_before_work(tmp_path, capsys):
    (tmp_path / "d").mkdir()
    with pytest.raises(SystemExit) as e:
        zone_cli.main(["--json", str(tmp_path / "d")])
    assert e.value.code == 2
    assert "is a directory" in capsys.readouterr().err


def test_cli_cavitation_flag_is_the_floored_model(capsys):
    """--cavitation: the vacuum-floored plant, whose upper boundary at p_r 0.1 lies at
    x0 ~0.52 (6 turns inside), against the thesis model's 0.43."""
    assert zone_cli.main(["--p-r", "0.1", "--cavitation"]) == 0
    out = capsys.readouterr().out
    assert "model: vacuum floor" in out
    row = next(ln for ln in out.splitlines() if ln.strip().startswith("0.100")).split()
    assert float(row[2]) == pytest.approx(0.521, abs=0.01)


def test_cli_writes_json_and_plot(tmp_path):
    js, png = tmp_path / "zone.json", tmp_path / "zone.png"
    assert (
        zone_cli.main(
            [
                "--v-off",
                "0.15",
                "--v-amp",
                "0.1",
                "--t-l",
                "0.058",
                "--p-r",
                "0:0.1:0.05",
                "--json",
                str(js),
                "--plot",
                str(png),
            ]
        )
        == 0
    )
    data = json.loads(js.read_text())
    for key in ("conventional", "p_r", "lower", "upper", "w_d_lower", "w_d_upper"):
        assert key in data
    assert set(data["conventional"]) >= {"gain_db", "peak_db", "w_peak"}
    assert len(data["p_r"]) == 3
    assert png.stat().st_size > 10_000


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="v_amp"):
        find_zone(v_amp=0.0)
    with pytest.raises(ValueError, match="p_r"):
        find_zone(p_r=[0.1, 1.2])
    with pytest.raises(ValueError, match="x0_range"):
        find_zone(x0_range=(0.5, 0.1))
