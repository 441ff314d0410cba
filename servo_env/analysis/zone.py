"""The operating zone of the new configuration (thesis chapter 7) and its master graph.

For an input ``v_off + v_amp sin`` and a load ``t_l``:

* the conventional configuration's steady-state gain ``G_c`` and peak ``P_c``
  (``frequency.py``: quasi-static gain, refined peak);
* a tuning ``(x0, p_r)`` of the new configuration is **in the zone** when its
  gain ``G >= G_c`` and its peak ``P <= P_c``; its **zone margin** is
  ``min(G - G_c, P_c - P)`` dB, positive inside;
* for each ``p_r``, ``G`` and ``P`` rise with ``x0``: the **lower boundary** is the
  ``x0`` where ``G = G_c``, the **upper boundary** where ``P = P_c``.  A boundary
  that the search range ``x0_range`` does not contain is ``None``: no lower
  boundary means the gain never reaches ``G_c`` (no zone at that ``p_r``); no
  upper boundary means the peak stays below ``P_c`` however far ``x0`` opens.

The boundaries are bracketed on a log-spaced ``x0`` grid and refined with
``scipy.optimize.elementwise.find_root`` (Chandrupatla), all ``p_r`` at once.

The command line is ``servo_env.cli.zone``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import elementwise

from servo_env.analysis.frequency import steady_state_gain_db
from servo_env.analysis.resonance import resonance
from servo_env.model.oil import T_NOMINAL, params_at_temperature
from servo_env.model.options import ModelOptions
from servo_env.model.packing import pack_params
from servo_env.model.params import PlantParams, check_finite

X0_RANGE = (0.05, 2.0)


@dataclass
class TuningResponse:
    """Gain, peak (dB) and resonance frequency of a batch of tunings."""

    gain_db: np.ndarray
    peak_db: np.ndarray
    w_peak: np.ndarray


def evaluate(
    params: PlantParams,
    config,
    x0,
    p_r,
    v_off=0.15,
    v_amp=0.1,
    *,
    model: ModelOptions | dict | None = None,
    method: str | None = None,
) -> TuningResponse:
    """Steady-state gain, peak and ``w_d*`` of every plant; arguments broadcast together.

    ``model``: the plant's model options (``model.options.ModelOptions``; default the
    thesis's equations, no pressure floor).  ``method``: the peak search of
    ``resonance.resonance`` (default ``resonance.DEFAULT_METHOD``, the dwell;
    ``"periodic"`` for the one-period map, the atlas's).
    """
    prm, v_off, v_amp, shape = _plants(params, config, x0, p_r, v_off, v_amp, model)
    gain = steady_state_gain_db(prm, v_off, v_amp)
    res = resonance(prm, v_off, v_amp, method=method)
    return TuningResponse(
        gain.reshape(shape), res.peak_db.reshape(shape), res.w_peak.reshape(shape)
    )


def gain_db(
    params: PlantParams,
    config,
    x0,
    p_r,
    v_off=0.15,
    v_amp=0.1,
    *,
    model: ModelOptions | dict | None = None,
) -> np.ndarray:
    """The steady-state gain ``G`` (dB) of :func:`evaluate`, alone: no peak search."""
    prm, v_off, v_amp, shape = _plants(params, config, x0, p_r, v_off, v_amp, model)
    return steady_state_gain_db(prm, v_off, v_amp).reshape(shape)


def _plants(params, config, x0, p_r, v_off, v_amp, model):
    """Parameter rows, drive and shape of the broadcast tunings and conditions."""
    model = ModelOptions.coerce(model)
    b = np.broadcast_arrays(
        np.asarray(x0, float),
        np.asarray(p_r, float),
        np.asarray(v_off, float),
        np.asarray(v_amp, float),
        *[
            np.asarray(getattr(params, f), float)
            for f in ("alpha", "gamma", "c_im", "c_em", "t_l", "tau_v")
        ],
    )
    flat = [a.ravel() for a in b]
    pp = PlantParams(*flat[4:])
    prm = pack_params(
        flat[0].size, pp, config=config, x0=flat[0], p_r=flat[1], **model.pack_kwargs()
    )
    return prm, flat[2], flat[3], b[0].shape


def conventional(
    params: PlantParams,
    v_off=0.15,
    v_amp=0.1,
    *,
    model: ModelOptions | dict | None = None,
    method: str | None = None,
) -> TuningResponse:
    """The reference: the conventional configuration's gain ``G_c``, peak ``P_c``, ``w``."""
    return evaluate(params, "conventional", 1.0, 0.0, v_off, v_amp, model=model, method=method)


def zone_margin(resp: TuningResponse, ref: TuningResponse) -> np.ndarray:
    """``min(G - G_c, P_c - P)`` in dB: positive inside the zone."""
    return np.minimum(resp.gain_db - ref.gain_db, ref.peak_db - resp.peak_db)


@dataclass
class Zone:
    """The master graph for one input and load (``None`` where a boundary does not exist)."""

    v_off: float
    v_amp: float
    t_l: float
    temperature: float
    model: dict  # ModelOptions.as_dict()
    conventional: dict
    p_r: list
    lower: list
    upper: list
    w_d_lower: list
    w_d_upper: list
    exists: list
    x0_range: tuple
    grid_x0: list
    grid_margin: list  # margin on (p_r, grid_x0), for the plot's background
    seconds: float

    def to_json(self) -> dict:
        """The zone as a JSON-ready dict (``dataclasses.asdict``)."""
        return asdict(self)


def find_zone(
    v_off=0.15,
    v_amp=0.1,
    t_l=0.058,
    p_r=(0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45),
    *,
    temperature: float = T_NOMINAL,
    params: PlantParams | None = None,
    x0_range=X0_RANGE,
    n_grid: int = 14,
    xrtol: float = 2e-3,
    model: ModelOptions | dict | None = None,
) -> Zone:
    """The chapter-7 zone boundaries for each ``p_r`` (module docstring).

    ``model``: the plant's model options (default the thesis's equations).
    """
    t0 = time.perf_counter()
    model = ModelOptions.coerce(model)
    check_finite("v_amp", v_amp, 0.0, 1.5, lo_open=True)
    check_finite("v_off", v_off, -1.5, 1.5)
    p_r = check_finite("p_r", np.atleast_1d(p_r), 0.0, 1.0, hi_open=True)
    lo_x, hi_x = (float(v) for v in check_finite("x0_range", x0_range, 0.0, lo_open=True))
    if not lo_x < hi_x:
        raise ValueError(f"x0_range must be increasing; got {x0_range}")
    base = PlantParams() if params is None else params
    pp = params_at_temperature(temperature, base.replace(t_l=t_l))
    grid = np.geomspace(lo_x, hi_x, n_grid)
    X, R = np.meshgrid(grid, p_r)  # (n_pr, n_grid)
    # The reference and the grid in one batch (a plant's result does not depend on its
    # batch): the conventional circuit is row 0, as conventional() packs it.
    configs = np.array(["conventional"] + ["new"] * X.size)
    both = evaluate(
        pp,
        configs,
        np.concatenate([[1.0], X.ravel()]),
        np.concatenate([[0.0], R.ravel()]),
        v_off,
        v_amp,
        model=model,
    )
    ref = TuningResponse(both.gain_db[0], both.peak_db[0], both.w_peak[0])
    resp = TuningResponse(
        *(v[1:].reshape(X.shape) for v in (both.gain_db, both.peak_db, both.w_peak))
    )
    g_c, p_c = float(ref.gain_db), float(ref.peak_db)
    a = resp.gain_db - g_c  # rises with x0
    b = resp.peak_db - p_c  # rises with x0

    def boundary(vals, field):
        out = np.full(len(p_r), np.nan)
        # First grid crossing from below, per p_r.
        up = (vals[:, :-1] < 0) & (vals[:, 1:] >= 0)
        has = up.any(axis=1)
        k = np.argmax(up, axis=1)
        rows = np.flatnonzero(has)
        if rows.size:

            def f(lx, pr):
                # The lower boundary needs only the gain: no peak search for it.
                if field == "gain_db":
                    return gain_db(pp, "new", np.exp(lx), pr, v_off, v_amp, model=model) - g_c
                r = evaluate(pp, "new", np.exp(lx), pr, v_off, v_amp, model=model)
                return r.peak_db - p_c

            res = elementwise.find_root(
                f,
                (np.log(grid[k[rows]]), np.log(grid[k[rows] + 1])),
                args=(p_r[rows],),
                tolerances={"xatol": xrtol, "fatol": 1e-4},
            )
            out[rows] = np.exp(res.x)
        # Already past the reference at the smallest x0: boundary below the range.
        out[vals[:, 0] >= 0] = lo_x
        return out

    lower = boundary(a, "gain_db")
    upper = boundary(b, "peak_db")
    edges = np.concatenate([lower, upper])  # (``both`` above is the batch's response)
    ok = np.isfinite(edges)
    w_d = np.full(edges.shape, np.nan)
    if ok.any():
        w_d[ok] = evaluate(
            pp, "new", edges[ok], np.concatenate([p_r, p_r])[ok], v_off, v_amp, model=model
        ).w_peak
    exists = np.isfinite(lower) & (~np.isfinite(upper) | (upper > lower))

    def js(v):
        return [None if not np.isfinite(x) else round(float(x), 5) for x in v]

    margin = np.minimum(a, -b)
    return Zone(
        v_off=float(v_off),
        v_amp=float(v_amp),
        t_l=float(t_l),
        temperature=float(temperature),
        model=model.as_dict(),
        conventional={
            "gain_db": round(g_c, 5),
            "peak_db": round(p_c, 5),
            "w_peak": round(float(ref.w_peak), 5),
        },
        p_r=[round(float(v), 6) for v in p_r],
        lower=js(lower),
        upper=js(upper),
        w_d_lower=js(w_d[: len(p_r)]),
        w_d_upper=js(w_d[len(p_r) :]),
        exists=[bool(e) for e in exists],
        x0_range=(lo_x, hi_x),
        grid_x0=[float(v) for v in grid],
        grid_margin=np.round(margin, 5).tolist(),
        seconds=round(time.perf_counter() - t0, 3),
    )


def plot_zone(zone: Zone, path: str, title: str | None = None) -> None:
    """The master graph: ``x0`` against ``p_r``, zone shaded, ``w_d*`` marked on the boundaries."""
    # The figure without pyplot: no GUI backend machinery to import (the CLI's start-up).
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    p_r = np.array(zone.p_r)
    lo = np.array([np.nan if v is None else v for v in zone.lower])
    up = np.array([np.nan if v is None else v for v in zone.upper])
    hi_x = zone.x0_range[1]
    fig = Figure(figsize=(7, 5))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    m = np.array(zone.grid_margin)
    if len(p_r) > 1:
        # +-3 dB shows the zone's neighbourhood; the far field saturates.
        cs = ax.contourf(
            p_r,
            zone.grid_x0,
            m.T,
            levels=np.linspace(-3, 3, 13),
            cmap="RdBu",
            alpha=0.35,
            extend="both",
        )
        fig.colorbar(cs, ax=ax, label="zone margin min(G-Gc, Pc-P) [dB]")
    top = np.where(np.isfinite(up), up, hi_x)
    ex = np.array(zone.exists)
    ax.fill_between(
        p_r,
        np.where(ex, lo, np.nan),
        np.where(ex, top, np.nan),
        color="tab:green",
        alpha=0.35,
        label="operating zone",
    )
    ax.plot(p_r, lo, "o-", color="tab:blue", label="lower boundary (G = Gc)")
    ax.plot(p_r, up, "s-", color="tab:red", label="upper boundary (P = Pc)")
    for x, y, w in zip(p_r, lo, zone.w_d_lower, strict=True):
        if w is not None and np.isfinite(y):
            ax.annotate(
                f"{w:.2f}",
                (x, y),
                textcoords="offset points",
                xytext=(4, -10),
                fontsize=7,
                color="tab:blue",
            )
    for x, y, w in zip(p_r, up, zone.w_d_upper, strict=True):
        if w is not None and np.isfinite(y):
            ax.annotate(
                f"{w:.2f}",
                (x, y),
                textcoords="offset points",
                xytext=(4, 4),
                fontsize=7,
                color="tab:red",
            )
    ax.set_yscale("log")
    ax.set_xlabel("relief-valve back pressure p_r = P_r/P_s")
    ax.set_ylabel("metering orifice x0 = A_o/A_vmax")
    c = zone.conventional
    ax.set_title(
        title
        or (
            f"Operating zone, {zone.v_off:g} + {zone.v_amp:g} sin, "
            f"t_l {zone.t_l:g}, {zone.temperature:g} degC, model: "
            f"{ModelOptions.from_dict(zone.model).label()}\n"
            f"conventional: G_c {c['gain_db']:.2f} dB, P_c {c['peak_db']:.2f} dB"
            f" at w* {c['w_peak']:.2f}  (numbers: w_d* on the boundaries)"
        ),
        fontsize=9,
    )
    ax.legend(loc="lower right", fontsize=8)
    ax.set_ylim(zone.x0_range[0], hi_x)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
