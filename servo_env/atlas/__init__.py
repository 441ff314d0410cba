"""The zone atlas: its grids, building, B-spline interpolant, lookup and verification."""
