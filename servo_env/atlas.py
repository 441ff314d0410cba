"""Zone atlas: gain, peak and zone margin of every tuning over a grid of conditions.

Axes (all regular; ``x0`` is gridded in ``log x0``, where gain and peak are smooth):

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
(``zone.evaluate``).  The atlas interpolates

    A = G - G_c     (gain advantage, dB)
    B = P_c - P     (peak margin, dB)

over all six axes (a tensor-product cubic spline, ``scipy.interpolate.NdBSpline``)
and returns ``margin = min(A, B)``: interpolating ``A`` and
``B`` separately keeps the ``min``'s kink exact instead of smearing it.  The
interpolation error against direct computation at random points is measured
in ``tests/test_atlas.py`` (and printed by ``python -m servo_env.atlas --check``).

The file is a versioned ``.npz`` (``FORMAT_VERSION``) holding the axes, the
fields and the plant parameters and model options (``meta["model"]``,
``model_options.ModelOptions``) it was computed with.  The package ships two:
``data/atlas.npz`` for the thesis's equations (the default) and
``data/atlas_cavitation.npz`` for the vacuum-floored model (``cavitation=True``).
``python -m servo_env.atlas --out FILE [--cavitation]`` computes one (minutes, with
a progress bar; ``--quick`` for a coarse one); overwriting a shipped file needs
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

from .fileio import atomic_write
from .model_options import ModelOptions
from .oil import params_at_temperature
from .params import PlantParams
from .zone import conventional, evaluate

# 3: meta["model"] holds the model options (version 2 files predate the option and
# were computed with the vacuum floor).
FORMAT_VERSION = 3
AXES = ("x0", "p_r", "v_off", "ratio", "t_l", "temperature")
QUERY_ARGS = ("x0", "p_r", "v_off", "v_amp", "t_l", "temperature")  # what queries take
# Interpolation error bounds of the shipped atlas against direct computation
# (tests/test_atlas.py, tests/test_env.py): the zone margin -- the reward -- and
# its two components.  The components' worst errors sit where the other one sets
# the margin (e.g. a peak error at a tuning whose gain is 6 dB short).
ATLAS_TOL_DB = 0.1
COMPONENT_TOL_DB = 0.2

DEFAULT_GRID = {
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


# Spline degree per axis: cubic along all six.  Linear along p_r, t_l and T
# (half the terms) left 0.13-0.16 dB errors where the gain falls steeply at high
# back pressure and load; cubic brings the margin's worst error at 400 random
# points to 0.07 dB (tests/test_atlas.py measures it).
DEGREES = (3, 3, 3, 3, 3, 3)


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
    c = conventional(pp, cs[:, 0], cs[:, 1], model=model, method=method)
    ref = np.stack([c.gain_db, c.peak_db, c.w_peak], axis=1)
    ppt = PlantParams(*(np.repeat(np.broadcast_to(getattr(pp, f), len(cs)), nt) for f in
                        ("alpha", "gamma", "c_im", "c_em", "t_l", "tau_v")))
    r = evaluate(ppt, "new", np.tile(X0.ravel(), len(cs)), np.tile(PR.ravel(), len(cs)),
                 np.repeat(cs[:, 0], nt), np.repeat(cs[:, 1], nt), model=model, method=method)
    shape = (len(cs), nt)
    return r.gain_db.reshape(shape), r.peak_db.reshape(shape), r.w_peak.reshape(shape), ref


# Conditions per batch: the dwell's batches were already full at 4 x 176 plants; the
# climbed search's later calls hold a few per cent of the plants, and 16 conditions
# keep those calls' lanes busy.
CHUNK = {"dwell": 4, "periodic": 16}


def compute(grid: dict | None = None, params: PlantParams | None = None, *,
            model: ModelOptions | dict | None = None, chunk: int | None = None,
            progress: bool = True, method: str | None = None, ray: bool = False,
            ray_address: str | None = None) -> Atlas:
    """Compute an atlas over ``grid`` (dict of the six axes) for the base ``params``.

    ``model``: the plant's model options (default the thesis's equations).
    ``method``: the peak search (``frequency.resonance``; default ``"dwell"``).
    Conditions are evaluated ``chunk`` at a time, every tuning of a chunk in one
    batch (the plant core runs the batch in parallel over the cores).  ``ray``:
    each chunk is a Ray task instead (``servo_env.cluster``), on a local Ray
    (``ray.init()``) or the cluster at ``ray_address``; the result is the same bits.
    """
    from tqdm.auto import tqdm

    from .frequency import DEFAULT_METHOD

    method = DEFAULT_METHOD if method is None else method
    chunk = CHUNK.get(method, 4) if chunk is None else int(chunk)
    model = ModelOptions.coerce(model)
    grid = {k: np.asarray(v, float) for k, v in (grid or DEFAULT_GRID).items()}
    base = PlantParams() if params is None else params
    conds = _conditions(grid)
    nt = len(grid["x0"]) * len(grid["p_r"])
    gain = np.empty((len(conds), nt))
    peak = np.empty((len(conds), nt))
    wpk = np.empty((len(conds), nt))
    ref = np.empty((len(conds), 3))
    t0 = time.perf_counter()
    bar = tqdm(total=len(conds), desc="zone atlas", unit="cond", disable=not progress)
    starts = range(0, len(conds), chunk)
    if ray:
        from .cluster import map_chunks

        results = map_chunks([conds[s:s + chunk] for s in starts], grid, base, model, method,
                             address=ray_address, on_done=bar.update)
    else:
        def serial():
            for s in starts:
                out = compute_conditions(conds[s:s + chunk], grid, base, model, method)
                bar.update(len(out[3]))
                yield out
        results = serial()
    for s, (gn, pk, wp, rf) in zip(starts, results, strict=True):
        gain[s:s + len(rf)], peak[s:s + len(rf)], wpk[s:s + len(rf)] = gn, pk, wp
        ref[s:s + len(rf)] = rf
    bar.close()
    cshape = tuple(len(grid[k]) for k in AXES[2:])
    tshape = (len(grid["x0"]), len(grid["p_r"]))

    def tune_first(a):  # (cond, tuning) -> (x0, p_r, v_off, ratio, t_l, T)
        return np.moveaxis(a.reshape(cshape + tshape), (4, 5), (0, 1))

    meta = {"format_version": FORMAT_VERSION, "params": base.as_dict(),
            "model": model.as_dict(), "input": "sine", "method": method,
            "seconds": round(time.perf_counter() - t0, 1)}
    return Atlas(grid=grid, gain=tune_first(gain), peak=tune_first(peak), w_peak=tune_first(wpk),
                 ref_gain=ref[:, 0].reshape(cshape), ref_peak=ref[:, 1].reshape(cshape),
                 ref_w=ref[:, 2].reshape(cshape), meta=meta)


@dataclass
class Atlas:
    """A computed zone atlas; call :meth:`query` for interpolated values."""

    grid: dict
    gain: np.ndarray  # (x0, p_r, v_off, ratio, t_l, T)
    peak: np.ndarray
    w_peak: np.ndarray
    ref_gain: np.ndarray  # (v_off, ratio, t_l, T)
    ref_peak: np.ndarray
    ref_w: np.ndarray
    meta: dict

    def __post_init__(self):
        pts = [np.log(self.grid["x0"])] + [self.grid[k] for k in AXES[1:]]
        adv = self.gain - self.ref_gain[None, None]
        pmar = self.ref_peak[None, None] - self.peak
        self._lo = np.array([p[0] for p in pts])
        self._hi = np.array([p[-1] for p in pts])
        self._spline = _tensor_spline(pts, np.stack([adv, pmar, self.gain, self.peak,
                                                     self.w_peak], axis=-1))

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
        out = {k: v[..., j] for j, k in enumerate(("gain_advantage", "peak_margin", "gain",
                                                   "peak", "w_peak"))}
        out["margin"] = np.minimum(out["gain_advantage"], out["peak_margin"])
        out["in_zone"] = out["margin"] >= 0
        out["ref_gain"] = out["gain"] - out["gain_advantage"]
        out["ref_peak"] = out["peak"] + out["peak_margin"]
        return out

    def margin(self, x0, p_r, v_off, v_amp, t_l, temperature) -> np.ndarray:
        """Zone margin ``min(G - G_c, P_c - P)`` in dB (interpolated)."""
        v = self._spline(self.points(x0, p_r, v_off, v_amp, t_l, temperature))
        return np.minimum(v[..., 0], v[..., 1])

    def save(self, path) -> None:
        """Write the atlas to ``path`` (``.npz``) atomically: never a half-written file."""
        with atomic_write(path, suffix=".npz") as tmp:
            np.savez_compressed(tmp, **{f"axis_{k}": v for k, v in self.grid.items()},
                                gain=self.gain, peak=self.peak, w_peak=self.w_peak,
                                ref_gain=self.ref_gain, ref_peak=self.ref_peak,
                                ref_w=self.ref_w, meta=json.dumps(self.meta))

    @classmethod
    def load(cls, path=None) -> Atlas:
        """Load an atlas file (default: the shipped one); checks the format version."""
        path = default_path() if path is None else Path(path)
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format_version") != FORMAT_VERSION:
                raise ValueError(f"atlas {path} has format_version "
                                 f"{meta.get('format_version')}; this code reads "
                                 f"{FORMAT_VERSION}: rebuild it with python -m servo_env.atlas")
            ModelOptions.from_dict(meta["model"])  # refuses unknown or invalid options
            grid = {k: z[f"axis_{k}"] for k in AXES}
            return cls(grid=grid, gain=z["gain"], peak=z["peak"], w_peak=z["w_peak"],
                       ref_gain=z["ref_gain"], ref_peak=z["ref_peak"], ref_w=z["ref_w"], meta=meta)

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
    ap = argparse.ArgumentParser(prog="python -m servo_env.atlas",
                                 description="Compute (or check) a zone atlas.")
    ap.add_argument("--out", required=True, help="atlas file to write (or, with --check, read)")
    ap.add_argument("--quick", action="store_true", help="coarse grid (for trying things out)")
    ap.add_argument("--cavitation", action="store_true",
                    help="the vacuum-floored model (default: the thesis's equations)")
    ap.add_argument("--overwrite-package", action="store_true",
                    help="allow --out to be one of the atlases the package ships")
    ap.add_argument("--check", type=int, default=0, metavar="N",
                    help="measure interpolation error at N random points of --out")
    ap.add_argument("--method", choices=("dwell", "periodic"), default="dwell",
                    help="peak search: dwell (default, cold-start sine dwells) or periodic "
                         "(one-period map warm-started along frequency, faster)")
    ap.add_argument("--ray", action="store_true",
                    help="run the chunks of conditions as Ray tasks (pip install "
                         "'servo-tune[cluster]'); same bits as the serial build")
    ap.add_argument("--ray-address", default=None, metavar="ADDR",
                    help="join this Ray cluster (default: start a local one)")
    args = ap.parse_args(argv)
    from .fileio import unwritable_reason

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
        from .cluster import require_ray

        try:
            require_ray()
        except ImportError as e:
            ap.error(str(e))
    atlas = compute(QUICK_GRID if args.quick else DEFAULT_GRID,
                    model=ModelOptions(cavitation=args.cavitation), method=args.method,
                    ray=args.ray, ray_address=args.ray_address)
    atlas.save(args.out)
    print(f"wrote {args.out} ({atlas.meta['seconds']} s, model: {atlas.model.label()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
