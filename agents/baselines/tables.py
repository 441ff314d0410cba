"""Zone tables: the best tuning for each condition, looked up in the zone atlas.

The thesis proposes an on-line computer that keeps the new configuration in
its operating zone; the straightforward way to build it is a table, computed
offline from the master graphs, of the tuning to use for each condition.

``agents.baselines.search.TuningSearch`` (the oracle's search, without its local
refinement) finds in a candidate set of tunings (48 ``log x0`` x 26 ``p_r``, the
atlas's own ranges) the one of largest **zone margin** ``min(G - G_c, P_c - P)`` --
the env's default reward objective, before clipping -- at every condition of a grid.
``ZoneTable`` stores the result for a grid of
``(v_off, v_amp, t_l)`` at the nominal oil temperature (what a table made from
the thesis's nominal-plant master graphs knows) and interpolates it
multilinearly (in ``log x0``).  Like the atlas, the table grids the amplitude as a
fraction of the offset, ``ratio = v_amp / v_off``; lookups take ``v_amp``.  The
shipped table is ``agents/data/zone_table.json`` (9 x 9 x 9 conditions;
``python -m agents.baselines.tables`` rebuilds it from the shipped atlas).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from agents.baselines.search import TuningSearch
from agents.common.paths import DATA
from servo_env.atlas.atlas import Atlas
from servo_env.common.fileio import atomic_write_text
from servo_env.model.oil import T_NOMINAL
from servo_env.model.options import ModelOptions

DEFAULT_TABLE = DATA / "zone_table.json"


@dataclass
class ZoneTable:
    """Best tuning on a grid of ``(v_off, ratio, t_l)`` at one oil temperature."""

    v_off: np.ndarray
    ratio: np.ndarray
    t_l: np.ndarray
    x0: np.ndarray  # (len(v_off), len(ratio), len(t_l))
    p_r: np.ndarray
    margin: np.ndarray
    temperature: float = T_NOMINAL
    model: dict | None = None  # the atlas's model options (ModelOptions.as_dict())

    def __post_init__(self):
        """Set up the grid's bounds and the interpolant of ``(log x0, p_r)`` over it."""
        axes = (self.v_off, self.ratio, self.t_l)
        self._lo = np.array([a[0] for a in axes])
        self._hi = np.array([a[-1] for a in axes])
        self._f = RegularGridInterpolator(axes, np.stack([np.log(self.x0), self.p_r], -1))

    @classmethod
    def build(cls, atlas: Atlas, n: int = 9, temperature: float = T_NOMINAL) -> ZoneTable:
        """Tabulate the best candidate tuning on an ``n``-point grid per axis of the atlas's range.

        The candidates are ``TuningSearch`` without refinement: the 48 x 26 candidate grid.
        """
        b = atlas.bounds
        v_off, ratio, t_l = (np.linspace(*b[k], n) for k in ("v_off", "ratio", "t_l"))
        V, R, L = np.meshgrid(v_off, ratio, t_l, indexing="ij")
        x0, pr, m = TuningSearch(atlas, rounds=0)(V, R * V, L, temperature)
        shape = V.shape
        return cls(
            v_off,
            ratio,
            t_l,
            x0.reshape(shape),
            pr.reshape(shape),
            m.reshape(shape),
            temperature,
            atlas.model.as_dict(),
        )

    def lookup(self, v_off, v_amp, t_l) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated ``(x0, p_r)``; conditions outside the table are clipped onto it."""
        v_off, v_amp, t_l = np.broadcast_arrays(
            *(np.asarray(v, float) for v in (v_off, v_amp, t_l))
        )
        pts = np.clip(
            np.stack([v_off, v_amp / np.maximum(v_off, 1e-300), t_l], -1), self._lo, self._hi
        )
        v = self._f(pts)
        return np.exp(v[..., 0]), v[..., 1]

    def save(self, path) -> None:
        """Write the table to ``path`` as JSON (format 3), atomically."""
        d = {
            k: np.asarray(getattr(self, k)).tolist()
            for k in ("v_off", "ratio", "t_l", "x0", "p_r", "margin")
        }
        d["temperature"] = self.temperature
        d["model"] = self.model
        d["format_version"] = 3
        atomic_write_text(path, json.dumps(d, allow_nan=False))

    @classmethod
    def load(cls, path) -> ZoneTable:
        """The table :meth:`save` wrote at ``path``; a ``ValueError`` unless its format is 3."""
        d = json.loads(Path(path).read_text())
        if d.get("format_version") != 3:
            raise ValueError(
                f"{path}: zone-table format {d.get('format_version')!r}; this "
                "code reads 3 (rebuild it with python -m agents.baselines.tables)"
            )
        ModelOptions.from_dict(d["model"])
        v_off, ratio, t_l, x0, p_r, margin = (
            np.asarray(d[k], float) for k in ("v_off", "ratio", "t_l", "x0", "p_r", "margin")
        )
        return cls(
            v_off,
            ratio,
            t_l,
            x0,
            p_r,
            margin,
            d["temperature"],
            d["model"],
        )


def main() -> int:
    """``python -m agents.baselines.tables``: rebuild the shipped table from the shipped atlas."""
    table = ZoneTable.build(Atlas.load())
    table.save(DEFAULT_TABLE)
    print(
        f"wrote {DEFAULT_TABLE}: {table.x0.size} conditions, best margin "
        f"{table.margin.min():.2f} to {table.margin.max():.2f} dB"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
