"""Ray paths: the atlas's Ray build is the serial build's bits; a clear message without Ray."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from servo_env.atlas.build import compute
from servo_env.atlas.grid import QUICK_GRID
from servo_env.common import cluster


def test_without_ray_the_message_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ImportError, match=r"pip install 'servo-tune\[cluster\]'"):
        cluster.require_ray()


@pytest.mark.slow
def test_ray_atlas_same_bits_as_serial(ray_local):
    grid = {k: v[:2] for k, v in QUICK_GRID.items()}
    grid["x0"] = QUICK_GRID["x0"][::2]
    # The reference on a grid of its own, finer than the tunings', as the default atlas's.
    ref_grid = {
        "v_off": np.linspace(0.1, 0.2, 3),
        "ratio": np.linspace(0.3, 0.7, 3),
        "t_l": grid["t_l"],
        "temperature": grid["temperature"],
    }
    serial = compute(grid, progress=False, chunk=2, ref_grid=ref_grid)
    par = compute(grid, progress=False, chunk=3, ray=True, ref_grid=ref_grid)
    for f in ("gain", "peak", "w_peak", "ref_gain", "ref_peak", "ref_w", "ref_table"):
        np.testing.assert_array_equal(getattr(par, f), getattr(serial, f))
    assert serial.ref_table.shape == (3, 3, 2, 2, 3)
