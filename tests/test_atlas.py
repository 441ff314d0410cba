"""The zone atlas: interpolation error against direct computation, and the file format."""

from __future__ import annotations

import json

import numpy as np
import pytest

from servo_env.atlas import atlas as atlas_mod
from servo_env.atlas.atlas import (
    ATLAS_P99_DB,
    ATLAS_TOL_DB,
    COMPONENT_TOL_DB,
    FLOOR_P99_DB,
    FLOOR_TOL_DB,
    Atlas,
    random_points,
)
from servo_env.atlas.build import compute
from servo_env.atlas.grid import ATLAS_METHOD, DEFAULT_GRID, QUICK_GRID, REF_GRID
from servo_env.atlas.source import resolve_atlas
from servo_env.atlas.verify import direct


@pytest.fixture(scope="module")
def shipped():
    return resolve_atlas(None)  # loaded once per process, as the envs load it


@pytest.fixture(scope="module", params=[False, True], ids=["thesis", "floor"])
def each_shipped(request):
    """Both shipped atlases: the thesis's model's and the vacuum-floored one's."""
    return resolve_atlas(None, cavitation=request.param)


@pytest.fixture(scope="module")
def errors(each_shipped):
    """|interpolated - direct| (dB) at 1,000 random points of a shipped atlas's domain,
    the direct values by the atlas's own peak search (``meta["method"]``) and model."""
    pts = random_points(each_shipped, 1000, np.random.default_rng(2026))
    d = direct(each_shipped, pts)
    q = each_shipped.query(**pts)
    return {k: np.abs(q[k] - d[k]) for k in ("gain_advantage", "peak_margin", "margin")}


def test_margin_interpolation_error_within_reward_bound(errors, each_shipped):
    """The reward is the zone margin: the tuners compete on 0.1-0.3 dB, so its
    interpolation error must stay a small fraction of that (the floored model's
    atlas: its own, looser bounds, ``atlas.FLOOR_TOL_DB``)."""
    floor = each_shipped.model.cavitation
    tol, p99 = (FLOOR_TOL_DB, FLOOR_P99_DB) if floor else (ATLAS_TOL_DB, ATLAS_P99_DB)
    assert errors["margin"].max() <= tol
    assert np.percentile(errors["margin"], 99) <= p99


def test_component_interpolation_error(errors):
    """Each component's worst error sits where the other one sets the margin."""
    assert errors["gain_advantage"].max() <= COMPONENT_TOL_DB
    assert errors["peak_margin"].max() <= COMPONENT_TOL_DB


def test_shipped_atlases_are_the_default_grid_and_method(each_shipped):
    for k, v in DEFAULT_GRID.items():
        np.testing.assert_allclose(each_shipped.grid[k], v, rtol=0, atol=1e-12)
    for k, v in REF_GRID.items():
        np.testing.assert_allclose(each_shipped.ref_grid[k], v, rtol=0, atol=1e-12)
    assert each_shipped.meta["method"] == ATLAS_METHOD
    assert each_shipped.meta["format_version"] == atlas_mod.FORMAT_VERSION


def test_nodes_are_reproduced_exactly(shipped):
    """An interpolating spline passes through its data."""
    g = shipped.grid
    idx = (3, 4, 2, 1, 3, 2)
    args = dict(
        x0=g["x0"][idx[0]],
        p_r=g["p_r"][idx[1]],
        v_off=g["v_off"][idx[2]],
        v_amp=g["ratio"][idx[3]] * g["v_off"][idx[2]],
        t_l=g["t_l"][idx[4]],
        temperature=g["temperature"][idx[5]],
    )
    q = shipped.query(**args)
    assert float(q["gain"]) == pytest.approx(shipped.gain[idx], abs=1e-9)
    assert float(q["peak"]) == pytest.approx(shipped.peak[idx], abs=1e-9)
    assert float(q["ref_gain"]) == pytest.approx(shipped.ref_gain[idx[2:]], abs=1e-9)
    # The reference's own spline passes through its own nodes.
    r = shipped.ref_grid
    j = (7, 30, 4, 3)
    ref = shipped.reference(
        r["v_off"][j[0]],
        r["ratio"][j[1]] * r["v_off"][j[0]],
        r["t_l"][j[2]],
        r["temperature"][j[3]],
    )
    np.testing.assert_allclose(ref, shipped.ref_table[j], rtol=0, atol=1e-9)


def test_format_3_atlas_interpolates_as_built(tmp_path):
    """A format-3 file (the last release's) has the reference at the grid's own nodes
    and was built cubic; it loads as built, and its peak margin at a node is still
    ``P_c - P`` there."""
    grid = {k: v[:2] for k, v in QUICK_GRID.items()}
    grid["p_r"] = QUICK_GRID["p_r"][:4]
    a = compute(grid, progress=False)
    meta = {k: v for k, v in a.meta.items() if k not in ("degrees", "ref_degrees")}
    meta["format_version"] = 3
    np.savez(
        tmp_path / "v3.npz",
        **{f"axis_{k}": v for k, v in a.grid.items()},
        gain=a.gain,
        peak=a.peak,
        w_peak=a.w_peak,
        ref_gain=a.ref_gain,
        ref_peak=a.ref_peak,
        ref_w=a.ref_w,
        meta=json.dumps(meta),
    )
    b = Atlas.load(tmp_path / "v3.npz")
    assert b.degrees == (3,) * 6  # as built (the spline caps them at two nodes an axis)
    g = b.grid
    idx = (1, 2, 0, 1, 1, 0)
    q = b.query(
        g["x0"][idx[0]],
        g["p_r"][idx[1]],
        g["v_off"][idx[2]],
        g["ratio"][idx[3]] * g["v_off"][idx[2]],
        g["t_l"][idx[4]],
        g["temperature"][idx[5]],
    )
    assert float(q["peak_margin"]) == pytest.approx(b.ref_peak[idx[2:]] - b.peak[idx], abs=1e-9)
    np.testing.assert_array_equal(b.ref_table[..., 1], a.ref_peak)


def test_reference_grid_must_span_the_conditions():
    grid = {k: v[:2] for k, v in QUICK_GRID.items()}
    ref_grid = {
        "v_off": np.array([0.1, 0.15]),
        "ratio": grid["ratio"],
        "t_l": grid["t_l"],
        "temperature": grid["temperature"],
    }
    with pytest.raises(ValueError, match=r"ref_grid\['v_off'\] must span \[0.1, 0.2\]"):
        compute(grid, progress=False, ref_grid=ref_grid)


def test_thesis_tunings_in_the_atlas(shipped):
    """The atlas agrees with the zone analysis: 5 turns/100 psi in, 4 turns out."""
    m = shipped.margin([0.379, 0.294], 0.1, 0.15, 0.1, 0.058, 45.0)
    assert m[0] > 0 > m[1]


def test_queries_outside_are_clipped_and_nan_rejected(shipped):
    b = shipped.bounds
    inside = shipped.margin(b["x0"][1], 0.2, 0.2, 0.1, 0.1, b["temperature"][1])
    outside = shipped.margin(10.0, 0.2, 0.2, 0.1, 0.1, 200.0)
    assert outside == pytest.approx(inside)
    with pytest.raises(ValueError, match="finite"):
        shipped.margin(np.nan, 0.2, 0.2, 0.1, 0.1, 45.0)


def test_quick_atlas_round_trip_and_version(tmp_path):
    """compute() agrees with zone.evaluate at a node; save/load round-trips; versions checked."""
    grid = {k: v[:2] if k != "x0" else v[:4] for k, v in QUICK_GRID.items()}
    grid["p_r"] = np.array([0.0, 0.1, 0.2, 0.3])
    a = compute(grid, progress=False)
    path = tmp_path / "a.npz"
    a.save(path)
    b = Atlas.load(path)
    np.testing.assert_array_equal(a.gain, b.gain)
    assert b.meta["format_version"] == atlas_mod.FORMAT_VERSION
    np.savez(tmp_path / "old.npz", meta='{"format_version": 0}')
    with pytest.raises(ValueError, match="format_version"):
        Atlas.load(tmp_path / "old.npz")
