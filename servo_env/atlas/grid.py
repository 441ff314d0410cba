"""The zone atlas's grids and numerics: every choice of what is computed where.

Each constant is a decision, measured (the comments say against what):

* ``DEFAULT_GRID``, the tunings x conditions grid of the shipped atlas, refined
  where the per-axis interpolation error was largest; ``COARSE_GRID``, the grid
  before (kept for benchmarks); ``QUICK_GRID`` for trying things out;
* ``REF_GRID``, the conventional reference's own, finer grid over the condition;
* ``DEGREES`` / ``REF_DEGREES``, the splines' degree per axis;
* ``ATLAS_METHOD``, the peak search, and the batch sizes ``CHUNK`` / ``REF_CHUNK``.
"""

from __future__ import annotations

import numpy as np

AXES = ("x0", "p_r", "v_off", "ratio", "t_l", "temperature")
QUERY_ARGS = ("x0", "p_r", "v_off", "v_amp", "t_l", "temperature")  # what queries take
# The default grid (849,420 tuning-condition pairs).  Each axis was refined where
# the per-axis interpolation error of the peak measured largest (300 random points,
# 1-D splines through each axis's nodes at the point's other coordinates):
#
# * ``x0``: 16 -> 26 nodes.  Along ``x0`` the resonance hops from the conventional-like
#   hump (``w*`` ~0.87) to the metered one (~0.42) and the peak has a kink there;
#   16 nodes left 0.039 dB at worst, 24 nodes 0.029, 28 nodes 0.024.
# * ``v_off`` 6 -> 11 and ``ratio`` 6 -> 9, closer together at small offset and large
#   ratio: where the command's trough ``v_off - v_amp`` falls to ~0.04 both circuits'
#   peaks break (a kink along the curve ``v_off (1 - ratio) = const``), 0.07-0.12 dB of
#   the coarse grid's error (0.03 of the new configuration's peak, the rest the
#   conventional reference's).
# * ``temperature`` 4 -> 6: a cubic through four points left 0.028 dB.
# * ``p_r`` and ``t_l`` stay (0.007 and 0.006 dB already).
DEFAULT_GRID = {
    "x0": np.geomspace(0.05, 1.5, 26),
    "p_r": np.linspace(0.0, 0.5, 11),
    "v_off": np.array([0.10, 0.115, 0.13, 0.145, 0.16, 0.18, 0.20, 0.225, 0.25, 0.275, 0.30]),
    "ratio": np.array([0.25, 0.34, 0.43, 0.50, 0.56, 0.60, 0.635, 0.665, 0.70]),
    "t_l": np.linspace(0.0, 0.232, 5),
    "temperature": np.linspace(30.0, 60.0, 6),
}
# The grid before (126,720 pairs): kept for the build-time benchmark and comparisons.
COARSE_GRID = {
    "x0": np.geomspace(0.05, 1.5, 16),
    "p_r": np.linspace(0.0, 0.5, 11),
    "v_off": np.linspace(0.10, 0.30, 6),
    "ratio": np.linspace(0.25, 0.70, 6),
    "t_l": np.linspace(0.0, 0.232, 5),
    "temperature": np.linspace(30.0, 60.0, 4),
}
QUICK_GRID = {
    "x0": np.geomspace(0.05, 1.5, 8),
    "p_r": np.linspace(0.0, 0.5, 6),
    "v_off": np.array([0.10, 0.20, 0.30]),
    "ratio": np.array([0.3, 0.7]),
    "t_l": np.array([0.0, 0.232]),
    "temperature": np.array([30.0, 60.0]),
}


# Spline degree per axis: cubic, but quadratic along ``v_off`` and ``ratio``.  Along
# those two the peak breaks where the command's trough nears the null region, and a
# cubic's ringing around the break spreads over the neighbouring intervals: on the
# default grid, at 1,000 random points (four seeds), cubic left the margin's worst
# error at 0.021-0.036 dB, quadratic there 0.017-0.020 dB (both with the reference
# below).  The reference's own spline is cubic on its finer grid.
DEGREES = (3, 3, 2, 2, 3, 3)
REF_DEGREES = (3, 3, 3, 3)

# The conventional reference's own grid over the condition axes.  One plant a
# condition, so it can be far finer than the tunings' grid: on the condition nodes
# of DEFAULT_GRID its peak, interpolated, was 0.028 dB off at worst (the kinks where
# its resonance leaves the range or the trough nears null); this grid costs a few
# per cent of the build.
REF_GRID = {
    "v_off": np.linspace(0.10, 0.30, 41),
    "ratio": np.linspace(0.25, 0.70, 37),
    "t_l": np.linspace(0.0, 0.232, 9),
    "temperature": np.linspace(30.0, 60.0, 7),
}
COND_AXES = AXES[2:]

# The atlas's peak search: the one-period map warm-started along frequency
# (``periodic.resonance``, its full grid sweep), not the analyses' cold-start dwell.
# It is the faster of the two (bench/bench_atlas.py), and it is the more
# faithful of the two to the definition of the peak, the largest amplitude ratio over
# ``cycle.W_GRID``'s range: at 1,408 pairs of the coarse grid its peaks differ
# from the dwell's by up to 0.071 dB, all at tunings without a resonance in range,
# where the dwell's refinement probes below the range (``w*`` 0.102) and the sweep
# returns ``AR(0.12)``, which a dense 120-frequency dwell reproduces to 0.0002 dB.
ATLAS_METHOD = "periodic"

# Conditions per batch: the dwell's batches were already full at 4 x 176 plants; the
# climbed search's later calls hold a few per cent of the plants, and 16 conditions
# keep those calls' lanes busy.
CHUNK = {"dwell": 4, "periodic": 16}
REF_CHUNK = 2048  # reference conditions per batch (one plant each)
