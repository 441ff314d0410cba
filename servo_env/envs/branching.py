"""Branching a batched core: environments that take another environment's exact state.

A simulator's privilege, for planners that search over futures (``track-planner``'s
beam of tuning sequences, ``agents.baselines.track_planner``).
:func:`copy_envs` sets environments ``dst_idx`` of a core to the state of
environments ``src_idx`` of a core of the same configuration (the same one, or
another): afterwards each copy's future under any actions is, bit for bit, its
source's.  The state is everything a step or a reset writes:

* the plant's ``(y, aux, t)`` (``PlantState``, the integrator's warm start included);
* the per-environment rows of :data:`ROWS`: parameters and input rows, set-points,
  step counters, shaft angle, samples, readings and observation frame;
* the scenario, its table, and the generators (:data:`GENERATORS`), each *cloned*
  (``envs.pending.clone_generator``), so that the branches draw independently from
  the same state.

``tests/test_branching.py`` checks that a copy and its source give the same
observations and rewards, step after step, with the rig's sensors and the plant spread.
"""

from __future__ import annotations

import numpy as np

from servo_env.envs.pending import clone_generator

# Every per-environment array a step's or a reset's pending call writes
# (EnvCore.prepare_step / prepare_reset), with what observe() fills in.
ROWS = (
    "angle",
    "calibration",
    "cmd",
    "inp",
    "k",
    "n_clipped",
    "obs",
    "pr",
    "prm",
    "readings",
    "samples",
    "started",
    "u",
    "x0",
)
GENERATORS = ("rngs", "noise_rngs")


def _indices(core, idx, what: str) -> np.ndarray:
    a = np.asarray(idx)
    if a.ndim != 1 or a.dtype.kind not in "iu" or (a.size and (a.min() < 0 or a.max() >= core.n)):
        raise ValueError(f"{what} must be integers in [0, {core.n - 1}]; got {idx!r}")
    return a.astype(np.int64, copy=False)


def copy_envs(dst, dst_idx, src, src_idx) -> None:
    """Environments ``dst_idx`` of core ``dst`` take the state of ``src_idx`` of ``src``.

    ``dst`` and ``src`` are cores of one configuration (``ValueError`` otherwise);
    ``dst_idx`` distinct, ``src_idx`` of the same length (a source may be copied to
    several environments).  ``dst`` may be ``src``: the sources are read before any
    row is written.
    """
    if type(dst) is not type(src) or dst.cfg != src.cfg:
        raise ValueError("copy_envs needs two cores of the same type and configuration")
    d = dst.check_idx(dst_idx)
    s = _indices(src, src_idx, "src_idx")
    if s.shape != d.shape:
        raise ValueError(f"src_idx must have {d.size} entries, as dst_idx; got {s.size}")
    if not src.started[s].all():
        raise ValueError("copy_envs copies started environments only: reset the sources first")
    rows = {name: getattr(src, name)[s] for name in ROWS}
    state = (src.state.y[s], src.state.aux[s], src.state.t[s])
    table = src.table[s]
    lists = {name: [getattr(src, name)[b] for b in s] for name in ("scenarios", *GENERATORS)}
    if table.shape[1] != dst.table.shape[1]:  # one core's episodes ran past its horizon
        if table.shape[1] > dst.table.shape[1]:
            dst.table = dst._grown_table(table.shape[1])
        rows_ = dst.table.shape[1]
        table = np.stack([dst._build_table(sc, rows_) for sc in lists["scenarios"]])
    for name, v in rows.items():
        getattr(dst, name)[d] = v
    dst.state.y[d], dst.state.aux[d], dst.state.t[d] = state
    dst.table[d] = table
    for b, sc in zip(d, lists["scenarios"], strict=True):
        dst.scenarios[b] = sc  # a Scenario is immutable: shared
    for name in GENERATORS:
        target = getattr(dst, name)
        for b, g in zip(d, lists[name], strict=True):
            target[b] = None if g is None else clone_generator(g)


def gather(core, src_idx) -> None:
    """Environment ``b`` of ``core`` takes environment ``src_idx[b]``'s state, for every ``b``."""
    copy_envs(core, np.arange(core.n), core, src_idx)
