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
(``analysis.zone.conventional``, by ``build.compute``), and for each tuning the gain
``G`` and peak ``P``
(``analysis.zone.evaluate``), the peak by ``ATLAS_METHOD``.  The atlas interpolates

    A = G - G_c     (gain advantage, dB): a 6-axis spline through the nodes' A
    B = P_c - P     (peak margin, dB):    P_c(condition) + (-P)(tuning, condition)

with tensor-product splines (``interpolant.TensorSpline``, degrees ``DEGREES``): ``-P``
over all six axes, ``P_c`` over the four condition axes on the
reference's own, finer grid (``REF_GRID``: one plant a condition), so neither
circuit's kinks blur the other's.  It returns ``margin = min(A, B)``: interpolating
``A`` and ``B`` separately keeps the ``min``'s kink exact instead of smearing it.
The interpolation error against direct computation at random points is measured
in ``tests/test_atlas.py`` (and printed by ``python -m servo_env.cli.atlas --check``).

The file is a versioned ``.npz`` (``FORMAT_VERSION``) holding the axes, the
fields and the plant parameters and model options (``meta["model"]``,
``model.options.ModelOptions``) it was computed with.  The package ships two:
``data/atlas.npz`` for the thesis's equations (the default) and
``data/atlas_cavitation.npz`` for the vacuum-floored model (``cavitation=True``).
``python -m servo_env.cli.atlas --out FILE [--cavitation]`` computes one (with a
progress bar; ``--coarse`` for the previous release's grid, ``--quick`` for trying
things out; build times are on the docs' speed page); overwriting a shipped file
needs ``--overwrite-package``.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from importlib import resources
from os import PathLike
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from servo_env.atlas.grid import AXES, COND_AXES, QUERY_ARGS
from servo_env.atlas.interpolant import AtlasInterpolant, TensorSpline
from servo_env.atlas.quantities import zone_quantities
from servo_env.common.fileio import atomic_write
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


def default_path(cavitation: bool = False) -> Path:
    """The atlas shipped with the package for the thesis's model, or the floored one."""
    name = "atlas_cavitation.npz" if cavitation else "atlas.npz"
    return Path(str(resources.files("servo_env") / "data" / name))


def _check_ref_grid(grid: dict[str, np.ndarray], ref_grid: dict[str, np.ndarray]) -> None:
    """A reference grid spans exactly the condition ranges of ``grid``, increasing."""
    for k in COND_AXES:
        r = ref_grid[k]
        if r.ndim != 1 or len(r) < 2 or np.any(np.diff(r) <= 0):
            raise ValueError(f"ref_grid[{k!r}] must be increasing with at least 2 nodes")
        if not (np.isclose(r[0], grid[k][0]) and np.isclose(r[-1], grid[k][-1])):
            raise ValueError(
                f"ref_grid[{k!r}] must span [{grid[k][0]:g}, {grid[k][-1]:g}] "
                f"as the grid does; got [{r[0]:g}, {r[-1]:g}]"
            )


@dataclass
class Atlas:
    """A computed zone atlas; call :meth:`query` for interpolated values.

    ``interpolant`` (:class:`AtlasInterpolant`) holds the two splines every consumer
    evaluates; the arrays below are the computed nodes they interpolate.
    """

    grid: dict[str, np.ndarray]  # axis name -> its nodes (AXES)
    gain: np.ndarray  # (x0, p_r, v_off, ratio, t_l, T)
    peak: np.ndarray
    w_peak: np.ndarray
    ref_gain: np.ndarray  # (v_off, ratio, t_l, T): the reference at the grid's conditions
    ref_peak: np.ndarray
    ref_w: np.ndarray
    meta: dict[str, Any]
    # The reference on its own grid (``REF_GRID``): ``(G_c, P_c, w_c)`` per node.  None:
    # the grid's condition nodes (``ref_gain``, ``ref_peak``, ``ref_w``), as in format 3.
    ref_grid: dict[str, np.ndarray] | None = None
    ref_table: np.ndarray | None = None
    # The two splines, made by __post_init__ from the arrays above.
    interpolant: AtlasInterpolant = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Check ``ref_grid`` (default: the grid's condition nodes) and fit the two splines."""
        if self.ref_grid is None:
            self.ref_grid = {k: self.grid[k] for k in COND_AXES}
            self.ref_table = np.stack([self.ref_gain, self.ref_peak, self.ref_w], axis=-1)
        self.ref_grid = {k: np.asarray(self.ref_grid[k], float) for k in COND_AXES}
        _check_ref_grid(self.grid, self.ref_grid)
        pts = [np.log(self.grid["x0"])] + [self.grid[k] for k in AXES[1:]]
        # Columns: A = G - G_c (the reference at the grid's own nodes: G and G_c share
        # their smooth variation, which cancels), -P, G, w_peak.  B = P_c - P adds the
        # reference's own spline to -P (the reference is constant along the tunings, so
        # this is the 6-D spline of P_c - P whenever the two grids coincide).
        adv = self.gain - self.ref_gain[None, None]
        tuning = TensorSpline.fit(
            pts, np.stack([adv, -self.peak, self.gain, self.w_peak], axis=-1), tuple(self.degrees)
        )
        # ref_table comes with ref_grid (load, build) or was made above
        reference = TensorSpline.fit(
            [self.ref_grid[k] for k in COND_AXES],
            cast(np.ndarray, self.ref_table),
            tuple(self.ref_degrees),
        )
        self.interpolant = AtlasInterpolant(tuning, reference)

    @property
    def degrees(self) -> tuple[int, ...]:
        """Spline degree per axis (format 3 files: cubic throughout, as built)."""
        return tuple(self.meta.get("degrees", (3,) * len(AXES)))

    @property
    def ref_degrees(self) -> tuple[int, ...]:
        """The reference spline's degrees: ``meta["ref_degrees"]``, else ``degrees[2:]``."""
        return tuple(self.meta.get("ref_degrees", self.degrees[2:]))

    def reference(
        self, v_off: ArrayLike, v_amp: ArrayLike, t_l: ArrayLike, temperature: ArrayLike
    ) -> np.ndarray:
        """Interpolated ``(G_c, P_c, w_c)`` ``(..., 3)`` of the conventional reference."""
        pts = self.points(
            self.grid["x0"][0], self.grid["p_r"][0], v_off, v_amp, t_l, temperature
        )  # the tuning is not used
        return self.interpolant.reference(pts[..., 2:])

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        """Valid range of each axis (queries outside are clipped onto the grid).

        ``v_amp`` is added for convenience: its range at the extreme offsets,
        ``(ratio_min v_off_min, ratio_max v_off_max)``; a condition is inside only
        if its ``v_amp / v_off`` is within ``ratio``'s range too.
        """
        b = {k: (float(self.grid[k][0]), float(self.grid[k][-1])) for k in AXES}
        b["v_amp"] = (b["ratio"][0] * b["v_off"][0], b["ratio"][1] * b["v_off"][1])
        return b

    def require_within(self, channel: str, lo: float, hi: float, what: str) -> None:
        """``ValueError`` naming ``what`` unless ``[lo, hi]`` lies within ``bounds[channel]``.

        To 1e-9 (:attr:`bounds`): outside the grid the reward is not known.
        """
        alo, ahi = self.bounds[channel]
        if lo < alo - 1e-9 or hi > ahi + 1e-9:
            raise ValueError(
                f"{what}: {channel} ranges over [{lo:g}, {hi:g}], outside the "
                f"atlas's [{alo:g}, {ahi:g}] where the reward is known"
            )

    def points(
        self,
        x0: ArrayLike,
        p_r: ArrayLike,
        v_off: ArrayLike,
        v_amp: ArrayLike,
        t_l: ArrayLike,
        temperature: ArrayLike,
    ) -> np.ndarray:
        """Stack and clip query coordinates into the grid, ``log x0`` first.

        See :meth:`AtlasInterpolant.coordinates`.
        """
        return self.interpolant.coordinates(x0, p_r, v_off, v_amp, t_l, temperature)

    def query(
        self,
        x0: ArrayLike,
        p_r: ArrayLike,
        v_off: ArrayLike,
        v_amp: ArrayLike,
        t_l: ArrayLike,
        temperature: ArrayLike,
    ) -> dict[str, np.ndarray]:
        """Interpolated ``gain_advantage``, ``peak_margin``, ``margin`` (dB) and more.

        ``margin = min(gain_advantage, peak_margin)``; ``in_zone = margin >= 0``;
        ``ref_gain = gain - gain_advantage`` and ``ref_peak = peak + peak_margin``
        are the conventional reference.  Arguments broadcast together.
        """
        pts = self.points(x0, p_r, v_off, v_amp, t_l, temperature)
        v, r = self.interpolant.components(pts)
        out = zone_quantities(*self.interpolant.split_margins(v, r))
        out["gain"] = v[..., 2]
        out["peak"] = -v[..., 1]
        out["w_peak"] = v[..., 3]
        out["in_zone"] = out["margin"] >= 0
        out["ref_gain"] = out["gain"] - out["gain_advantage"]
        out["ref_peak"] = r[..., 1]
        return out

    def margin(
        self,
        x0: ArrayLike,
        p_r: ArrayLike,
        v_off: ArrayLike,
        v_amp: ArrayLike,
        t_l: ArrayLike,
        temperature: ArrayLike,
    ) -> np.ndarray:
        """Zone margin ``min(G - G_c, P_c - P)`` in dB (interpolated)."""
        pts = self.points(x0, p_r, v_off, v_amp, t_l, temperature)
        return zone_quantities(*self.interpolant.margins(pts))["margin"]

    def save(self, path: str | PathLike[str]) -> None:
        """Write the atlas to ``path`` (``.npz``) atomically: never a half-written file."""
        ref_grid = cast("dict[str, np.ndarray]", self.ref_grid)  # set by __post_init__
        with atomic_write(path, suffix=".npz") as tmp:
            # numpy's stub types **kwds against allow_pickle: bool; arrays are what it takes
            np.savez_compressed(
                tmp,
                **{f"axis_{k}": v for k, v in self.grid.items()},  # type: ignore[arg-type]
                gain=self.gain,
                peak=self.peak,
                w_peak=self.w_peak,
                ref_gain=self.ref_gain,
                ref_peak=self.ref_peak,
                ref_w=self.ref_w,
                ref_table=cast(np.ndarray, self.ref_table),
                **{f"ref_axis_{k}": v for k, v in ref_grid.items()},  # type: ignore[arg-type]
                meta=json.dumps(self.meta),
            )

    @classmethod
    def load(cls, path: str | PathLike[str] | None = None) -> Atlas:
        """Load an atlas file (default: the shipped one); checks the format version.

        A missing file raises ``FileNotFoundError``; anything else that is not a whole
        atlas file (not a zip, truncated, a member missing or of the wrong kind, not a
        regular file) a ``ValueError`` naming the file.
        """
        path = default_path() if path is None else Path(path)
        if not path.exists():
            raise FileNotFoundError(f"atlas {path} does not exist")
        if not path.is_file():
            raise ValueError(f"atlas {path} is not a regular file")
        try:
            return cls._load(path)
        except (
            OSError,
            EOFError,
            KeyError,
            AttributeError,
            TypeError,
            ValueError,
            zipfile.BadZipFile,
        ) as e:
            if isinstance(e, ValueError) and str(e).startswith(f"atlas {path}"):
                raise
            raise ValueError(
                f"atlas {path} is not a readable atlas file ({type(e).__name__}: {e}); "
                "rebuild it with python -m servo_env.cli.atlas"
            ) from None

    @classmethod
    def _load(cls, path: Path) -> Atlas:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format_version") not in READABLE_VERSIONS:
                raise ValueError(
                    f"atlas {path} has format_version "
                    f"{meta.get('format_version')}; this code reads "
                    f"{READABLE_VERSIONS}: rebuild it with "
                    "python -m servo_env.cli.atlas"
                )
            ModelOptions.from_dict(meta["model"])  # refuses unknown or invalid options
            grid = {k: z[f"axis_{k}"] for k in AXES}
            own = "ref_table" in z.files
            return cls(
                grid=grid,
                gain=z["gain"],
                peak=z["peak"],
                w_peak=z["w_peak"],
                ref_gain=z["ref_gain"],
                ref_peak=z["ref_peak"],
                ref_w=z["ref_w"],
                meta=meta,
                ref_grid={k: z[f"ref_axis_{k}"] for k in COND_AXES} if own else None,
                ref_table=z["ref_table"] if own else None,
            )

    def params(self) -> PlantParams:
        """The plant parameters the atlas was computed with."""
        return PlantParams(**self.meta["params"])

    @property
    def model(self) -> ModelOptions:
        """The model options the atlas was computed with."""
        return ModelOptions.from_dict(self.meta["model"])


def random_points(atlas: Atlas, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``n`` uniform random points inside the atlas (log-uniform in ``x0``)."""
    b = atlas.bounds
    pts = {k: rng.uniform(*b[k], n) for k in AXES[1:]}
    pts["x0"] = np.exp(rng.uniform(np.log(b["x0"][0]), np.log(b["x0"][1]), n))
    pts["v_amp"] = pts.pop("ratio") * pts["v_off"]
    return {k: pts[k] for k in QUERY_ARGS}
