"""Building a zone atlas: every tuning of a grid at every condition, by direct computation.

:func:`compute` evaluates the new configuration's gain and peak
(``analysis.zone.evaluate``) for each tuning of the grid at each condition, and the
conventional reference (``analysis.zone.conventional``) on its own grid, in chunks of
conditions -- serially or as Ray tasks (``servo_env.common.cluster``; each task one
numba thread, so Ray's CPUs are the parallelism).  A plant's result does not depend
on its batch nor on the thread count, so any split gives the same bits.  The result
is an :class:`~servo_env.atlas.atlas.Atlas`.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from servo_env.analysis.zone import conventional, evaluate
from servo_env.atlas.atlas import FORMAT_VERSION, Atlas, _check_ref_grid
from servo_env.atlas.grid import (
    ATLAS_METHOD,
    CHUNK,
    COND_AXES,
    DEFAULT_GRID,
    DEGREES,
    REF_CHUNK,
    REF_DEGREES,
    REF_GRID,
)
from servo_env.common.cluster import map_tasks
from servo_env.model.oil import params_at_temperature
from servo_env.model.options import ModelOptions
from servo_env.model.params import PlantParams


def _conditions(grid: dict) -> np.ndarray:
    """Every condition ``(v_off, v_amp, t_l, T)`` of ``grid``, in the atlas's order."""
    return np.array(
        [
            (vo, r * vo, tl, T)
            for vo, r, tl, T in itertools.product(
                grid["v_off"], grid["ratio"], grid["t_l"], grid["temperature"]
            )
        ]
    )


def compute_conditions(
    cs: np.ndarray, grid: dict, base: PlantParams, model: ModelOptions, method: str | None = None
) -> tuple[np.ndarray, ...]:
    """Gain, peak, ``w_d*`` and the reference of every tuning of ``grid`` at conditions ``cs``.

    Shapes ``(len(cs), tunings)`` and, for the reference, ``(len(cs), 3)``; all in one
    batch.

    A plant's result does not depend on its batch, so any split of the conditions
    (serial chunks, Ray tasks) gives the same bits.
    """
    X0, PR = np.meshgrid(grid["x0"], grid["p_r"], indexing="ij")
    nt = X0.size
    pp = params_at_temperature(cs[:, 3], base.replace(t_l=cs[:, 2]))
    ref = _reference(pp, cs, model, method)
    ppt = PlantParams(
        *(
            np.repeat(np.broadcast_to(getattr(pp, f), len(cs)), nt)
            for f in ("alpha", "gamma", "c_im", "c_em", "t_l", "tau_v")
        )
    )
    r = evaluate(
        ppt,
        "new",
        np.tile(X0.ravel(), len(cs)),
        np.tile(PR.ravel(), len(cs)),
        np.repeat(cs[:, 0], nt),
        np.repeat(cs[:, 1], nt),
        model=model,
        method=method,
    )
    shape = (len(cs), nt)
    return r.gain_db.reshape(shape), r.peak_db.reshape(shape), r.w_peak.reshape(shape), ref


def compute_reference(
    cs: np.ndarray, base: PlantParams, model: ModelOptions, method: str | None = None
) -> np.ndarray:
    """The conventional reference ``(G_c, P_c, w_c)`` ``(len(cs), 3)`` at conditions ``cs``.

    ``cs`` has rows ``(v_off, v_amp, t_l, T)``; one batch, and any split gives the same
    bits.
    """
    return _reference(
        params_at_temperature(cs[:, 3], base.replace(t_l=cs[:, 2])), cs, model, method
    )


def _reference(pp: PlantParams, cs: np.ndarray, model: ModelOptions, method) -> np.ndarray:
    c = conventional(pp, cs[:, 0], cs[:, 1], model=model, method=method)
    return np.stack([c.gain_db, c.peak_db, c.w_peak], axis=1)


def compute_job(
    kind: str,
    cs: np.ndarray,
    grid: dict,
    base: PlantParams,
    model: ModelOptions,
    method: str | None,
):
    """One chunk of an atlas build: ``"pairs"`` or ``"reference"``.

    ``"pairs"``: :func:`compute_conditions`, every tuning of ``cs``; ``"reference"``:
    :func:`compute_reference`.
    """
    if kind == "pairs":
        return compute_conditions(cs, grid, base, model, method)
    return compute_reference(cs, base, model, method)


def _ray_job(kind, cs, grid, base, model, method):
    """:func:`compute_job` as a Ray task: one numba thread (Ray's CPUs are the parallelism)."""
    import numba

    numba.set_num_threads(1)
    return compute_job(kind, cs, grid, base, model, method)


def _ref_conditions(ref_grid: dict) -> np.ndarray:
    """Every condition ``(v_off, v_amp, t_l, T)`` of a reference grid, C order."""
    return np.array(
        [
            (vo, r * vo, tl, T)
            for vo, r, tl, T in itertools.product(*(ref_grid[k] for k in COND_AXES))
        ]
    )


def compute(
    grid: dict | None = None,
    params: PlantParams | None = None,
    *,
    model: ModelOptions | dict | None = None,
    chunk: int | None = None,
    progress: bool = True,
    method: str | None = None,
    ray: bool = False,
    ray_address: str | None = None,
    ref_grid: dict | None = None,
) -> Atlas:
    """Compute an atlas over ``grid`` (dict of the six axes) for the base ``params``.

    ``model``: the plant's model options (default the thesis's equations).
    ``method``: the peak search (``analysis.resonance.resonance``; default ``ATLAS_METHOD``).
    ``ref_grid``: the conventional reference's own grid over the four condition axes
    (same ranges as ``grid``'s); default ``REF_GRID`` for the default grid, else the
    grid's own condition nodes (no extra plants).
    Conditions are evaluated ``chunk`` at a time, every tuning of a chunk in one
    batch (the plant core runs the batch in parallel over the cores).  ``ray``:
    each chunk is a Ray task instead (``servo_env.common.cluster``), on a local Ray
    (``ray.init()``) or the cluster at ``ray_address``; the result is the same bits.
    """
    from tqdm.auto import tqdm

    method = ATLAS_METHOD if method is None else method
    chunk = CHUNK.get(method, 4) if chunk is None else int(chunk)
    model = ModelOptions.coerce(model)
    if ref_grid is None and (grid is None or grid is DEFAULT_GRID):
        ref_grid = REF_GRID
    grid = {k: np.asarray(v, float) for k, v in (grid or DEFAULT_GRID).items()}
    if ref_grid is not None:
        ref_grid = {k: np.asarray(ref_grid[k], float) for k in COND_AXES}
        _check_ref_grid(grid, ref_grid)
    base = PlantParams() if params is None else params
    conds = _conditions(grid)
    rconds = _ref_conditions(ref_grid) if ref_grid is not None else conds[:0]
    nt = len(grid["x0"]) * len(grid["p_r"])
    gain = np.empty((len(conds), nt))
    peak = np.empty((len(conds), nt))
    wpk = np.empty((len(conds), nt))
    ref = np.empty((len(conds), 3))
    rtab = np.empty((len(rconds), 3))
    t0 = time.perf_counter()
    starts = range(0, len(conds), chunk)
    rstarts = range(0, len(rconds), REF_CHUNK)
    jobs = [("pairs", conds[s : s + chunk]) for s in starts] + [
        ("reference", rconds[s : s + REF_CHUNK]) for s in rstarts
    ]
    # Progress in plants: a pairs job holds every tuning of its conditions.
    plants = [len(cs) * (nt + 1) if kind == "pairs" else len(cs) for kind, cs in jobs]
    bar = tqdm(
        total=sum(plants), desc="zone atlas", unit="plant", unit_scale=True, disable=not progress
    )
    if ray:
        results = map_tasks(
            _ray_job,
            [(kind, cs, grid, base, model, method) for kind, cs in jobs],
            address=ray_address,
            on_done=lambda i: bar.update(plants[i]),
        )
    else:

        def serial():
            for (kind, cs), m in zip(jobs, plants, strict=True):
                out = compute_job(kind, cs, grid, base, model, method)
                bar.update(m)
                yield out

        results = serial()
    results = list(results)
    for s, (gn, pk, wp, rf) in zip(starts, results[: len(starts)], strict=True):
        gain[s : s + len(rf)], peak[s : s + len(rf)], wpk[s : s + len(rf)] = gn, pk, wp
        ref[s : s + len(rf)] = rf
    for s, rt in zip(rstarts, results[len(starts) :], strict=True):
        rtab[s : s + len(rt)] = rt
    bar.close()
    cshape = tuple(len(grid[k]) for k in COND_AXES)
    tshape = (len(grid["x0"]), len(grid["p_r"]))

    def tune_first(a):  # (cond, tuning) -> (x0, p_r, v_off, ratio, t_l, T)
        return np.moveaxis(a.reshape(cshape + tshape), (4, 5), (0, 1))

    meta = {
        "format_version": FORMAT_VERSION,
        "params": base.as_dict(),
        "model": model.as_dict(),
        "input": "sine",
        "method": method,
        "degrees": list(DEGREES),
        "ref_degrees": list(REF_DEGREES),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    ref_table = (
        None if ref_grid is None else rtab.reshape((*(len(ref_grid[k]) for k in COND_AXES), 3))
    )
    return Atlas(
        grid=grid,
        gain=tune_first(gain),
        peak=tune_first(peak),
        w_peak=tune_first(wpk),
        ref_gain=ref[:, 0].reshape(cshape),
        ref_peak=ref[:, 1].reshape(cshape),
        ref_w=ref[:, 2].reshape(cshape),
        meta=meta,
        ref_grid=ref_grid,
        ref_table=ref_table,
    )
