"""The plant model: parameters, orifices, signals, the equations and their integrator."""

from servo_env.common.numba_cache import refresh_once

refresh_once()  # before numba loads a cached function compiled from older sources
