"""The batched plant integrator: Dormand-Prince 5(4) in numba, plants side by side.

Integration: an adaptive Dormand-Prince 5(4) method per plant (FSAL, elementary step
control), compiled with numba.  Its kernel, ``dopri5_lanes``, integrates 8 to 16 plants
of a thread's chunk side by side in vectorised lanes, a plant's result the same bits
whichever lane it runs in; samples between steps come from cubic Hermite interpolation.
This module holds the checked entry point, :func:`simulate`, and the plants' state.
Accuracy against ``scipy.integrate.solve_ivp`` (Radau, rtol 1e-9) is a test.
"""

from __future__ import annotations

import numba
import numpy as np

from servo_env.model.dopri5_lanes import (
    FAIL_NONFINITE,
    FAIL_OK,
    FAIL_STEP,
    LANES_MIN,
    _simulate_batch,
    _simulate_chunk,
)
from servo_env.model.packing import A_ROUTE, N_AUX, N_PARAM, N_STATE, X_V
from servo_env.model.params import check_finite
from servo_env.model.signals import N_INPUT

__all__ = [
    "ATOL",
    "FAIL_NONFINITE",
    "FAIL_OK",
    "FAIL_STEP",
    "RTOL",
    "IntegrationError",
    "PlantState",
    "simulate",
]


class IntegrationError(RuntimeError):
    """The integrator could not advance a plant (step collapse or a non-finite state)."""


class PlantState:
    """State of a batch of plants: continuous ``y`` ``(n, 4)``, discrete ``aux``, time ``t``.

    ``y`` columns are ``x_v, p1, p2, phi``; ``aux`` holds the DCV route (+1/-1), its
    switching timer and the integrator's last step size (a warm start).
    """

    def __init__(self, y, t=0.0):
        y = np.array(y, dtype=float, ndmin=2)
        if y.shape[1] != N_STATE:
            raise ValueError(f"y must have shape (n, {N_STATE}); got {y.shape}")
        check_finite("y", y)
        self.y = y
        self.t = np.broadcast_to(np.asarray(t, dtype=float), (len(y),)).copy()
        self.aux = np.zeros((len(y), N_AUX))
        self.aux[:, A_ROUTE] = np.where(y[:, X_V] >= 0, 1.0, -1.0)

    def __len__(self):
        """The number of plants."""
        return len(self.y)

    def copy(self) -> PlantState:
        """A copy, every array copied."""
        s = PlantState.__new__(PlantState)
        s.y, s.t, s.aux = self.y.copy(), self.t.copy(), self.aux.copy()
        return s

    def take(self, idx) -> PlantState:
        """The plants ``idx`` (any numpy index), copied."""
        s = PlantState.__new__(PlantState)
        s.y, s.t, s.aux = self.y[idx].copy(), self.t[idx].copy(), self.aux[idx].copy()
        return s


RTOL, ATOL = 1e-7, 1e-9


def simulate(
    state: PlantState,
    prm: np.ndarray,
    inp: np.ndarray,
    duration,
    n_samples: int,
    *,
    rtol: float = RTOL,
    atol: float = ATOL,
    hmax: float = 0.5,
    out: np.ndarray | None = None,
    stats: np.ndarray | None = None,
    num_threads: int | None = None,
) -> np.ndarray:
    """Advance every plant of ``state`` by ``duration`` (t*), in place, in parallel.

    Returns samples ``(n, n_samples, 4)`` of ``y`` at ``t + (j + 1) duration / n_samples``
    (the last one is the new state).  ``duration`` may differ per plant.  Raises
    :class:`IntegrationError` naming the plants whose state could not be advanced;
    their state is then left as it was.  ``stats``, an optional ``(n, 3)`` int64 array,
    receives per plant the failure code (``FAIL_*``), accepted and rejected steps.
    ``num_threads`` (1 to ``numba.config.NUMBA_NUM_THREADS``) caps the threads of this
    call; ``None`` takes ``numba.get_num_threads()``.  The result does not depend on it.
    """
    # numba.config sets its options at import time: its stub does not list them.
    max_threads = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    if num_threads is not None and not (
        isinstance(num_threads, (int, np.integer))
        and not isinstance(num_threads, bool)
        and 1 <= num_threads <= max_threads
    ):
        raise ValueError(
            f"num_threads must be None or an int in [1, {max_threads}]; got {num_threads!r}"
        )
    n = len(state)
    if prm.shape != (n, N_PARAM) or inp.shape != (n, N_INPUT):
        raise ValueError(
            f"prm must be ({n}, {N_PARAM}) and inp ({n}, {N_INPUT}); "
            f"got {prm.shape} and {inp.shape}"
        )
    if n_samples < 1:
        raise ValueError(f"n_samples must be >= 1; got {n_samples}")
    dur = check_finite("duration", np.broadcast_to(duration, (n,)), 0.0, lo_open=True)
    if out is None:
        out = np.empty((n, n_samples, N_STATE))
    if stats is None:
        stats = np.zeros((n, 3), dtype=np.int64)
    elif stats.shape != (n, 3) or stats.dtype != np.int64:
        raise ValueError(
            f"stats must be an int64 array of shape ({n}, 3); got {stats.dtype} {stats.shape}"
        )
    else:
        stats[:] = 0
    y_new = state.y.copy()
    aux_new = state.aux.copy()
    # One chunk of lanes per thread: a chunk keeps its lanes full by refilling them.
    threads = numba.get_num_threads() if num_threads is None else int(num_threads)
    n_chunks = max(1, min(threads, n // LANES_MIN))
    args = (
        y_new,
        aux_new,
        state.t,
        dur / n_samples,
        n_samples,
        prm,
        inp,
        rtol,
        atol,
        hmax,
        out,
        stats,
    )
    if n_chunks == 1:  # no thread pool to wake, nor its thread count to read or set
        _simulate_chunk(0, n, *args)
    else:
        before = threads if num_threads is None else numba.get_num_threads()
        if before != n_chunks:
            numba.set_num_threads(n_chunks)
        try:
            _simulate_batch(*args, n_chunks)
        finally:
            if before != n_chunks:
                numba.set_num_threads(before)
    bad = np.flatnonzero(stats[:, 0] != FAIL_OK)
    if bad.size:
        raise IntegrationError(
            f"integration failed for plants {bad[:10].tolist()} "
            f"(codes {stats[bad[:10], 0].tolist()}); state unchanged"
        )
    state.y[:] = y_new
    state.aux[:] = aux_new
    state.t += dur
    return out
