"""The zone atlas: its grids, building, B-spline interpolant, lookup and verification."""

from servo_env.common.numba_cache import refresh_once

refresh_once()  # before numba loads a cached function compiled from older sources
