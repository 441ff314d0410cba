"""Zone atlas: gain, peak and zone margin of every tuning over a grid of conditions.

Axes (``x0`` is gridded in ``log x0``, where gain and peak are smooth; the nodes of an
axis need not be evenly spaced, and ``DEFAULT_GRID`` puts them closer where the
interpolation error was largest):

    x0, p_r                     -- the tuning of the new configuration
    v_off, ratio, t_l, T (degC) -- the condition: input offset, amplitude as a
                                   fraction of the offset (``ratio = v_amp / v_off``),
                                   load, oil temperature

The amplitude is gridded relative to the offset because the response changes
fastest as the command's trough ``v_off - v_amp`` nears the null region (jump
phenomena at the conventional's resonance appear there, and the peak turns
kinky); ``ratio <= 0.70`` keeps the trough at least 30 % of the offset and covers
the thesis's standard input (``0.15 + 0.1 sin``, ratio 0.67).  Queries take
``v_amp`` and convert.

For each condition the conventional reference ``G_c``, ``P_c`` is computed too
(``zone.conventional``), and for each tuning the gain ``G`` and peak ``P``
(``zone.evaluate``), the peak by ``ATLAS_METHOD``.  The atlas interpolates

    A = G - G_c     (gain advantage, dB): a 6-axis spline through the nodes' A
    B = P_c - P     (peak margin, dB):    P_c(condition) + (-P)(tuning, condition)

with tensor-product splines (``scipy.interpolate.NdBSpline``, degrees
``DEGREES``): ``-P`` over all six axes, ``P_c`` over the four condition axes on the
reference's own, finer grid (``REF_GRID``: one plant a condition), so neither
circuit's kinks blur the other's.  It returns ``margin = min(A, B)``: interpolating
``A`` and ``B`` separately keeps the ``min``'s kink exact instead of smearing it.
The interpolation error against direct computation at random points is measured
in ``tests/test_atlas.py`` (and printed by ``python -m servo_env.atlas.query --check``).

The file is a versioned ``.npz`` (``FORMAT_VERSION``) holding the axes, the
fields and the plant parameters and model options (``meta["model"]``,
``model_options.ModelOptions``) it was computed with.  The package ships two:
``data/atlas.npz`` for the thesis's equations (the default) and
``data/atlas_cavitation.npz`` for the vacuum-floored model (``cavitation=True``).
``python -m servo_env.atlas.query --out FILE [--cavitation]`` computes one (about 9
minutes here, with a progress bar; ``--coarse`` for the last release's grid, about
75 s, ``--quick`` for trying things out); overwriting a shipped file needs
``--overwrite-package``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.interpolate import NdBSpline, make_interp_spline

from servo_env.analysis.zone import conventional, evaluate
from servo_env.atlas.grid import (  # noqa: F401  (re-exported: the atlas's public names)
    ATLAS_METHOD,
    AXES,
    CHUNK,
    COARSE_GRID,
    COND_AXES,
    DEFAULT_GRID,
    DEGREES,
    QUERY_ARGS,
    QUICK_GRID,
    REF_CHUNK,
    REF_DEGREES,
    REF_GRID,
)
from servo_env.common.fileio import atomic_write
from servo_env.model.oil import params_at_temperature
from servo_env.model.options import ModelOptions
from servo_env.model.params import PlantParams

# 3: meta["model"] holds the model options (version 2 files predate the option and
# were computed with the vacuum floor).  4: the reference on its own grid
# (``ref_axis_*``, ``ref_table``) and the spline degrees in ``meta``; version 3 files
# (cubic, the reference at the grid's nodes) still load and interpolate as built.
FORMAT_VERSION = 4
READABLE_VERSIONS = (3, 4)
# Interpolation error bounds of the shipped atlas against direct computation
# (tests/test_atlas.py, tests/test_env.py): the zone margin -- the reward -- and
# its two components.  The components' worst errors sit where the other one sets
# the margin (e.g. a peak error at a tuning whose gain is 6 dB short).  Measured at
# 1,000 random points (seeds 2026 and 0): thesis's model margin max 0.023 / 0.026 dB,
# p99 0.0029 / 0.0043; peak margin max 0.023 / 0.027, gain advantage 0.003.
ATLAS_TOL_DB = 0.03  # worst margin error
ATLAS_P99_DB = 0.01  # its 99th percentile
COMPONENT_TOL_DB = 0.05
# The vacuum-floored model's atlas, same grid: margin max 0.037 / 0.028 dB, p99
# 0.0088 / 0.0133 (the floor clips the inlet chamber near resonance and adds kinks
# of its own); held to its own, looser bounds.
FLOOR_TOL_DB = 0.05
FLOOR_P99_DB = 0.02


def _tensor_spline(points, values, degrees=DEGREES) -> NdBSpline:
    """Tensor-product interpolating spline, built one axis at a time.

    Interpolation is linear and separable, so fitting 1-D splines along each axis
    in turn (``make_interp_spline``, not-a-knot ends) yields the tensor-product
    coefficients; ``NdBSpline`` evaluates them locally, ``prod(k + 1)`` terms a point.
    """
    c = values
    knots = []
    for ax, (p, k) in enumerate(zip(points, degrees, strict=True)):
        k = min(k, len(p) - 1)
        s = make_interp_spline(p, c, k=k, axis=ax)
        knots.append(s.t)
        c = np.moveaxis(s.c, 0, ax)
    return NdBSpline(tuple(knots), c, tuple(min(k, len(p) - 1)
                                            for p, k in zip(points, degrees, strict=True)))


def default_path(cavitation: bool = False) -> Path:
    """The atlas shipped with the package for the thesis's model, or the floored one."""
    name = "atlas_cavitation.npz" if cavitation else "atlas.npz"
    return Path(str(resources.files("servo_env") / "data" / name))


def _conditions(grid: dict) -> np.ndarray:
    """Every condition ``(v_off, v_amp, t_l, T)`` of ``grid``, in the atlas's order."""
    return np.array([(vo, r * vo, tl, T) for vo, r, tl, T in
                     itertools.product(grid["v_off"], grid["ratio"], grid["t_l"],
                                       grid["temperature"])])


def compute_conditions(cs: np.ndarray, grid: dict, base: PlantParams, model: ModelOptions,
                       method: str | None = None) -> tuple[np.ndarray, ...]:
    """Gain, peak, ``w_d*`` ``(len(cs), tunings)`` and the reference ``(len(cs), 3)`` of
    every tuning of ``grid`` at conditions ``cs``, all in one batch.

    A plant's result does not depend on its batch, so any split of the conditions
    (serial chunks, Ray tasks) gives the same bits.
    """
    X0, PR = np.meshgrid(grid["x0"], grid["p_r"], indexing="ij")
    nt = X0.size
    pp = params_at_temperature(cs[:, 3], base.replace(t_l=cs[:, 2]))
    ref = _reference(pp, cs, model, method)
    ppt = PlantParams(*(np.repeat(np.broadcast_to(getattr(pp, f), len(cs)), nt) for f in
                        ("alpha", "gamma", "c_im", "c_em", "t_l", "tau_v")))
    r = evaluate(ppt, "new", np.tile(X0.ravel(), len(cs)), np.tile(PR.ravel(), len(cs)),
                 np.repeat(cs[:, 0], nt), np.repeat(cs[:, 1], nt), model=model, method=method)
    shape = (len(cs), nt)
    return r.gain_db.reshape(shape), r.peak_db.reshape(shape), r.w_peak.reshape(shape), ref


def compute_reference(cs: np.ndarray, base: PlantParams, model: ModelOptions,
                      method: str | None = None) -> np.ndarray:
    """The conventional reference ``(G_c, P_c, w_c)`` ``(len(cs), 3)`` at conditions
    ``cs`` (rows ``(v_off, v_amp, t_l, T)``), in one batch; any split gives the same bits."""
    return _reference(params_at_temperature(cs[:, 3], base.replace(t_l=cs[:, 2])), cs,
                      model, method)


def _reference(pp: PlantParams, cs: np.ndarray, model: ModelOptions, method) -> np.ndarray:
    c = conventional(pp, cs[:, 0], cs[:, 1], model=model, method=method)
    return np.stack([c.gain_db, c.peak_db, c.w_peak], axis=1)


def compute_job(kind: str, cs: np.ndarray, grid: dict, base: PlantParams,
                model: ModelOptions, method: str | None):
    """One chunk of an atlas build: ``"pairs"`` (:func:`compute_conditions`, every
    tuning of ``cs``) or ``"reference"`` (:func:`compute_reference`)."""
    if kind == "pairs":
        return compute_conditions(cs, grid, base, model, method)
    return compute_reference(cs, base, model, method)


def _ref_conditions(ref_grid: dict) -> np.ndarray:
    """Every condition ``(v_off, v_amp, t_l, T)`` of a reference grid, C order."""
    return np.array([(vo, r * vo, tl, T) for vo, r, tl, T in
                     itertools.product(*(ref_grid[k] for k in COND_AXES))])


def compute(grid: dict | None = None, params: PlantParams | None = None, *,
            model: ModelOptions | dict | None = None, chunk: int | None = None,
            progress: bool = True, method: str | None = None, ray: bool = False,
            ray_address: str | None = None, ref_grid: dict | None = None) -> Atlas:
    """Compute an atlas over ``grid`` (dict of the six axes) for the base ``params``.

    ``model``: the plant's model options (default the thesis's equations).
    ``method``: the peak search (``frequency.resonance``; default ``ATLAS_METHOD``).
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
    jobs = [("pairs", conds[s:s + chunk]) for s in starts] + \
        [("reference", rconds[s:s + REF_CHUNK]) for s in rstarts]
    # Progress in plants: a pairs job holds every tuning of its conditions.
    plants = [len(cs) * (nt + 1) if kind == "pairs" else len(cs) for kind, cs in jobs]
    bar = tqdm(total=sum(plants), desc="zone atlas", unit="plant", unit_scale=True,
               disable=not progress)
    if ray:
        from servo_env.common.cluster import map_chunks

        results = map_chunks(jobs, grid, base, model, method, address=ray_address,
                             on_done=lambda i: bar.update(plants[i]))
    else:
        def serial():
            for (kind, cs), m in zip(jobs, plants, strict=True):
                out = compute_job(kind, cs, grid, base, model, method)
                bar.update(m)
                yield out
        results = serial()
    results = list(results)
    for s, (gn, pk, wp, rf) in zip(starts, results[:len(starts)], strict=True):
        gain[s:s + len(rf)], peak[s:s + len(rf)], wpk[s:s + len(rf)] = gn, pk, wp
        ref[s:s + len(rf)] = rf
    for s, rt in zip(rstarts, results[len(starts):], strict=True):
        rtab[s:s + len(rt)] = rt
    bar.close()
    cshape = tuple(len(grid[k]) for k in COND_AXES)
    tshape = (len(grid["x0"]), len(grid["p_r"]))

    def tune_first(a):  # (cond, tuning) -> (x0, p_r, v_off, ratio, t_l, T)
        return np.moveaxis(a.reshape(cshape + tshape), (4, 5), (0, 1))

    meta = {"format_version": FORMAT_VERSION, "params": base.as_dict(),
            "model": model.as_dict(), "input": "sine", "method": method,
            "degrees": list(DEGREES), "ref_degrees": list(REF_DEGREES),
            "seconds": round(time.perf_counter() - t0, 1)}
    ref_table = None if ref_grid is None else \
        rtab.reshape(tuple(len(ref_grid[k]) for k in COND_AXES) + (3,))
    return Atlas(grid=grid, gain=tune_first(gain), peak=tune_first(peak), w_peak=tune_first(wpk),
                 ref_gain=ref[:, 0].reshape(cshape), ref_peak=ref[:, 1].reshape(cshape),
                 ref_w=ref[:, 2].reshape(cshape), meta=meta, ref_grid=ref_grid,
                 ref_table=ref_table)


def _check_ref_grid(grid: dict, ref_grid: dict) -> None:
    """A reference grid spans exactly the condition ranges of ``grid``, increasing."""
    for k in COND_AXES:
        r = ref_grid[k]
        if r.ndim != 1 or len(r) < 2 or np.any(np.diff(r) <= 0):
            raise ValueError(f"ref_grid[{k!r}] must be increasing with at least 2 nodes")
        if not (np.isclose(r[0], grid[k][0]) and np.isclose(r[-1], grid[k][-1])):
            raise ValueError(f"ref_grid[{k!r}] must span [{grid[k][0]:g}, {grid[k][-1]:g}] "
                             f"as the grid does; got [{r[0]:g}, {r[-1]:g}]")


@dataclass
class Atlas:
    """A computed zone atlas; call :meth:`query` for interpolated values."""

    grid: dict
    gain: np.ndarray  # (x0, p_r, v_off, ratio, t_l, T)
    peak: np.ndarray
    w_peak: np.ndarray
    ref_gain: np.ndarray  # (v_off, ratio, t_l, T): the reference at the grid's conditions
    ref_peak: np.ndarray
    ref_w: np.ndarray
    meta: dict
    # The reference on its own grid (``REF_GRID``): ``(G_c, P_c, w_c)`` per node.  None:
    # the grid's condition nodes (``ref_gain``, ``ref_peak``, ``ref_w``), as in format 3.
    ref_grid: dict | None = None
    ref_table: np.ndarray | None = None

    def __post_init__(self):
        if self.ref_grid is None:
            self.ref_grid = {k: self.grid[k] for k in COND_AXES}
            self.ref_table = np.stack([self.ref_gain, self.ref_peak, self.ref_w], axis=-1)
        self.ref_grid = {k: np.asarray(self.ref_grid[k], float) for k in COND_AXES}
        _check_ref_grid(self.grid, self.ref_grid)
        pts = [np.log(self.grid["x0"])] + [self.grid[k] for k in AXES[1:]]
        self._lo = np.array([p[0] for p in pts])
        self._hi = np.array([p[-1] for p in pts])
        # Columns: A = G - G_c (the reference at the grid's own nodes: G and G_c share
        # their smooth variation, which cancels), -P, G, w_peak.  B = P_c - P adds the
        # reference's own spline to -P (the reference is constant along the tunings, so
        # this is the 6-D spline of P_c - P whenever the two grids coincide).
        adv = self.gain - self.ref_gain[None, None]
        self._spline = _tensor_spline(pts, np.stack([adv, -self.peak, self.gain, self.w_peak],
                                                    axis=-1), tuple(self.degrees))
        self._ref_spline = _tensor_spline([self.ref_grid[k] for k in COND_AXES],
                                          self.ref_table, tuple(self.ref_degrees))

    @property
    def degrees(self) -> tuple:
        """Spline degree per axis (format 3 files: cubic throughout, as built)."""
        return tuple(self.meta.get("degrees", (3,) * len(AXES)))

    @property
    def ref_degrees(self) -> tuple:
        return tuple(self.meta.get("ref_degrees", self.degrees[2:]))

    def reference(self, v_off, v_amp, t_l, temperature) -> np.ndarray:
        """Interpolated ``(G_c, P_c, w_c)`` ``(..., 3)`` of the conventional reference."""
        pts = self.points(self.grid["x0"][0], self.grid["p_r"][0], v_off, v_amp, t_l,
                          temperature)  # the tuning is not used
        return self._ref_spline(pts[..., 2:])

    @property
    def bounds(self) -> dict:
        """Valid range of each axis (queries outside are clipped onto the grid).

        ``v_amp`` is added for convenience: its range at the extreme offsets,
        ``(ratio_min v_off_min, ratio_max v_off_max)``; a condition is inside only
        if its ``v_amp / v_off`` is within ``ratio``'s range too.
        """
        b = {k: (float(self.grid[k][0]), float(self.grid[k][-1])) for k in AXES}
        b["v_amp"] = (b["ratio"][0] * b["v_off"][0], b["ratio"][1] * b["v_off"][1])
        return b

    def points(self, x0, p_r, v_off, v_amp, t_l, temperature) -> np.ndarray:
        """Stack and clip query coordinates into the grid, ``log x0`` first."""
        b = np.broadcast_arrays(*(np.asarray(v, float) for v in
                                  (x0, p_r, v_off, v_amp, t_l, temperature)))
        if not all(np.all(np.isfinite(v)) for v in b):
            raise ValueError("atlas query coordinates must be finite")
        pts = np.stack([np.log(np.maximum(b[0], 1e-300)), b[1], b[2],
                        b[3] / np.maximum(b[2], 1e-300), b[4], b[5]], axis=-1)
        return np.clip(pts, self._lo, self._hi)

    def query(self, x0, p_r, v_off, v_amp, t_l, temperature) -> dict:
        """Interpolated ``gain_advantage``, ``peak_margin``, ``margin`` (dB) and more.

        ``margin = min(gain_advantage, peak_margin)``; ``in_zone = margin >= 0``;
        ``ref_gain = gain - gain_advantage`` and ``ref_peak = peak + peak_margin``
        are the conventional reference.  Arguments broadcast together.
        """
        pts = self.points(x0, p_r, v_off, v_amp, t_l, temperature)
        v = self._spline(pts)
        r = self._ref_spline(pts[..., 2:])
        out = {"gain_advantage": v[..., 0], "peak_margin": r[..., 1] + v[..., 1],
               "gain": v[..., 2], "peak": -v[..., 1], "w_peak": v[..., 3]}
        out["margin"] = np.minimum(out["gain_advantage"], out["peak_margin"])
        out["in_zone"] = out["margin"] >= 0
        out["ref_gain"] = out["gain"] - out["gain_advantage"]
        out["ref_peak"] = r[..., 1]
        return out

    def margin(self, x0, p_r, v_off, v_amp, t_l, temperature) -> np.ndarray:
        """Zone margin ``min(G - G_c, P_c - P)`` in dB (interpolated)."""
        pts = self.points(x0, p_r, v_off, v_amp, t_l, temperature)
        v = self._spline(pts)
        return np.minimum(v[..., 0], self._ref_spline(pts[..., 2:])[..., 1] + v[..., 1])

    def save(self, path) -> None:
        """Write the atlas to ``path`` (``.npz``) atomically: never a half-written file."""
        with atomic_write(path, suffix=".npz") as tmp:
            np.savez_compressed(tmp, **{f"axis_{k}": v for k, v in self.grid.items()},
                                gain=self.gain, peak=self.peak, w_peak=self.w_peak,
                                ref_gain=self.ref_gain, ref_peak=self.ref_peak,
                                ref_w=self.ref_w, ref_table=self.ref_table,
                                **{f"ref_axis_{k}": v for k, v in self.ref_grid.items()},
                                meta=json.dumps(self.meta))

    @classmethod
    def load(cls, path=None) -> Atlas:
        """Load an atlas file (default: the shipped one); checks the format version."""
        path = default_path() if path is None else Path(path)
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format_version") not in READABLE_VERSIONS:
                raise ValueError(f"atlas {path} has format_version "
                                 f"{meta.get('format_version')}; this code reads "
                                 f"{READABLE_VERSIONS}: rebuild it with python -m servo_env.atlas.query")
            ModelOptions.from_dict(meta["model"])  # refuses unknown or invalid options
            grid = {k: z[f"axis_{k}"] for k in AXES}
            own = "ref_table" in z.files
            return cls(grid=grid, gain=z["gain"], peak=z["peak"], w_peak=z["w_peak"],
                       ref_gain=z["ref_gain"], ref_peak=z["ref_peak"], ref_w=z["ref_w"], meta=meta,
                       ref_grid={k: z[f"ref_axis_{k}"] for k in COND_AXES} if own else None,
                       ref_table=z["ref_table"] if own else None)

    def params(self) -> PlantParams:
        return PlantParams(**self.meta["params"])

    @property
    def model(self) -> ModelOptions:
        """The model options the atlas was computed with."""
        return ModelOptions.from_dict(self.meta["model"])


def random_points(atlas: Atlas, n: int, rng: np.random.Generator) -> dict:
    """``n`` uniform random points inside the atlas (log-uniform in ``x0``)."""
    b = atlas.bounds
    pts = {k: rng.uniform(*b[k], n) for k in AXES[1:]}
    pts["x0"] = np.exp(rng.uniform(np.log(b["x0"][0]), np.log(b["x0"][1]), n))
    pts["v_amp"] = pts.pop("ratio") * pts["v_off"]
    return {k: pts[k] for k in QUERY_ARGS}


def direct(atlas: Atlas, pts: dict) -> dict:
    """Direct frequency-response computation at atlas points, for checking interpolation."""
    base = atlas.params()
    pp = params_at_temperature(pts["temperature"], base.replace(t_l=pts["t_l"]))
    method = atlas.meta.get("method", "dwell")  # files before the periodic search: dwell
    ref = conventional(pp, pts["v_off"], pts["v_amp"], model=atlas.model, method=method)
    r = evaluate(pp, "new", pts["x0"], pts["p_r"], pts["v_off"], pts["v_amp"],
                 model=atlas.model, method=method)
    adv = r.gain_db - ref.gain_db
    pm = ref.peak_db - r.peak_db
    return {"gain_advantage": adv, "peak_margin": pm, "margin": np.minimum(adv, pm)}


def check(atlas: Atlas, n: int = 200, seed: int = 0) -> dict:
    """Interpolation error (dB) at ``n`` random points: max, 99th and 95th percentiles."""
    pts = random_points(atlas, n, np.random.default_rng(seed))
    d = direct(atlas, pts)
    q = atlas.query(**pts)
    out = {}
    for k in ("gain_advantage", "peak_margin", "margin"):
        e = np.abs(q[k] - d[k])
        out[k] = {"max": float(e.max()), "p99": float(np.percentile(e, 99)),
                  "p95": float(np.percentile(e, 95)),
                  "mean": float(e.mean())}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m servo_env.atlas.query",
                                 description="Compute (or check) a zone atlas.")
    ap.add_argument("--out", required=True, help="atlas file to write (or, with --check, read)")
    ap.add_argument("--quick", action="store_true", help="coarse grid (for trying things out)")
    ap.add_argument("--cavitation", action="store_true",
                    help="the vacuum-floored model (default: the thesis's equations)")
    ap.add_argument("--overwrite-package", action="store_true",
                    help="allow --out to be one of the atlases the package ships")
    ap.add_argument("--check", type=int, default=0, metavar="N",
                    help="measure interpolation error at N random points of --out")
    ap.add_argument("--method", choices=("dwell", "periodic"), default=ATLAS_METHOD,
                    help="peak search: periodic (default: the one-period map warm-started "
                         "along frequency) or dwell (the analyses' cold-start sine dwells)")
    ap.add_argument("--coarse", action="store_true",
                    help="the grid before the refinement (126,720 pairs; for benchmarks)")
    ap.add_argument("--ray", action="store_true",
                    help="run the chunks of conditions as Ray tasks (pip install "
                         "'servo-tune[cluster]'); same bits as the serial build")
    ap.add_argument("--ray-address", default=None, metavar="ADDR",
                    help="join this Ray cluster (default: start a local one)")
    args = ap.parse_args(argv)
    from servo_env.common.fileio import unwritable_reason

    if args.check:
        if args.check < 1 or args.check > 100_000:
            ap.error(f"--check must be in [1, 100000]; got {args.check}")
        if not Path(args.out).is_file():
            ap.error(f"--out {args.out} is not an atlas file")
        print(json.dumps(check(Atlas.load(args.out), args.check), indent=1))
        return 0
    shipped = {default_path(False).resolve(), default_path(True).resolve()}
    if Path(args.out).resolve() in shipped and not args.overwrite_package:
        ap.error(f"--out {args.out} is an atlas the package ships (the env reads it); pass "
                 "--overwrite-package to replace it")
    if why := unwritable_reason(args.out):
        ap.error(f"cannot write {args.out}: {why}")
    if args.ray_address and not args.ray:
        ap.error("--ray-address needs --ray")
    if args.ray:
        from servo_env.common.cluster import require_ray

        try:
            require_ray()
        except ImportError as e:
            ap.error(str(e))
    if args.quick and args.coarse:
        ap.error("--quick and --coarse are two grids: give one")
    grid = QUICK_GRID if args.quick else COARSE_GRID if args.coarse else DEFAULT_GRID
    atlas = compute(grid,
                    model=ModelOptions(cavitation=args.cavitation), method=args.method,
                    ray=args.ray, ray_address=args.ray_address)
    atlas.save(args.out)
    print(f"wrote {args.out} ({atlas.meta['seconds']} s, model: {atlas.model.label()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
