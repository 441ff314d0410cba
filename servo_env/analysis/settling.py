"""The settling-time optimiser (the thesis's chapter-8 extension 2) and its map.

For a condition (load ``t_l``, loop ``eps``, step ``v_from -> v_to``) the new
configuration's tuning ``(x0, p_r)`` is chosen to minimise the 2 % settling time
``t_s`` of the closed-loop step (``analysis.step``), subject to

* **gain**: its static speed gain ``G = (phi_ss(v_to) - phi_ss(v_from)) / (v_to -
  v_from)`` at least the conventional loop's at the same ``eps`` (the operating
  zone's first condition, carried to the step), and
* **overshoot** at most ``overshoot_max`` percent (default 5).

:func:`optimise`: every tuning of a grid (``x0`` log-spaced over ``X0_RANGE``,
``p_r`` over ``[0, PR_MAX]``) in one batch, then ``scipy.optimize.minimize``
(Nelder-Mead in ``(log x0, p_r)``, within the bounds) from the best feasible grid
points on the penalised objective
``t_s + 100 max(0, G_c - G) / G_c + max(0, overshoot - overshoot_max)``; the
optimum reported is the best feasible point found, grid or refined.  ``t_s`` is
piecewise continuous in the tuning (it jumps where a ripple's peak crosses the band),
hence a derivative-free method and several starts.

:func:`settling_map`: the closed-loop counterpart of the master graph.  For each
load and back pressure, the best ``x0`` alone (the grid, then
``scipy.optimize.minimize_scalar`` between the best point's neighbours), and
``t_s / t_s,conventional``: below 1 the new configuration settles faster, within both
constraints.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from servo_env.analysis.step import step_response
from servo_env.model.options import ModelOptions
from servo_env.model.packing import pack_params
from servo_env.model.params import PlantParams

X0_RANGE = (0.1, 2.0)
PR_MAX = 0.6
# The master graph's back pressures (0 .. 450 psi) and loads (half to four times the rig's).
MAP_PR = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45)
DURATION = 60.0  # t* of each step record: the slowest feasible tunings settle in ~20


def _params(t_l: float, params: PlantParams | None) -> PlantParams:
    return replace(PlantParams() if params is None else params, t_l=float(t_l))


def evaluate(pp: PlantParams, eps: float, config, x0, p_r, v_from, v_to) -> dict:
    """Settling time, overshoot and static gain of tunings (arrays), as one batch."""
    x0, p_r = np.broadcast_arrays(np.asarray(x0, float), np.asarray(p_r, float))
    prm = pack_params(
        x0.size,
        pp,
        config=config,
        x0=x0.ravel(),
        p_r=p_r.ravel(),
        **ModelOptions(eps=eps).pack_kwargs(),
    )
    s = step_response(prm, v_from, v_to, duration=DURATION)
    m = s.metrics
    gain = (m["phi_ss"] - s.phi_0) / (v_to - v_from)
    return {
        "t_s": m["settling_2"].reshape(x0.shape),
        "overshoot": m["overshoot"].reshape(x0.shape),
        "gain": gain.reshape(x0.shape),
        "w_d": m["w_d"].reshape(x0.shape),
    }


def feasible(m: dict, conv: dict, overshoot_max: float) -> np.ndarray:
    """Both constraints met and the record settled: ``G >= G_c``, overshoot, finite ``t_s``."""
    return (
        (np.asarray(m["gain"]) >= conv["gain"])
        & (np.asarray(m["overshoot"]) <= overshoot_max)
        & np.isfinite(m["t_s"])
    )


def _scalar(d: dict) -> dict:
    return {k: float(np.ravel(v)[0]) for k, v in d.items()}


def optimise(
    t_l: float = 0.058,
    eps: float = 1.0,
    *,
    v_from: float = 0.05,
    v_to: float = 0.25,
    overshoot_max: float = 5.0,
    params: PlantParams | None = None,
    n_x0: int = 16,
    n_pr: int = 13,
    starts: int = 3,
) -> dict:
    """The tuning of least settling time within the constraints (module docstring).

    Returns the conventional loop's metrics, the optimum's ``x0``, ``p_r`` and
    metrics (``None`` if no grid point is feasible), and the grid itself.
    """
    if not v_to > v_from:
        raise ValueError(f"v_to must exceed v_from; got {v_from!r} -> {v_to!r}")
    if not 0 <= overshoot_max <= 100:
        raise ValueError(f"overshoot_max must be in [0, 100] percent; got {overshoot_max!r}")
    pp = _params(t_l, params)
    conv = _scalar(evaluate(pp, eps, "conventional", 1.0, 0.0, v_from, v_to))
    gx = np.geomspace(*X0_RANGE, n_x0)
    gp = np.linspace(0.0, PR_MAX, n_pr)
    X, R = np.meshgrid(gx, gp, indexing="ij")
    grid = evaluate(pp, eps, "new", X, R, v_from, v_to)
    ok = feasible(grid, conv, overshoot_max)
    out: dict[str, Any] = {
        "t_l": t_l,
        "eps": eps,
        "v_from": v_from,
        "v_to": v_to,
        "overshoot_max": overshoot_max,
        "conventional": conv,
        "grid": {"x0": gx.tolist(), "p_r": gp.tolist(), "feasible": ok.tolist()},
        "optimum": None,
    }
    if not ok.any():
        return out

    def penalised(z):
        x, p = float(np.exp(z[0])), float(z[1])
        m = _scalar(evaluate(pp, eps, "new", x, p, v_from, v_to))
        ts = m["t_s"] if np.isfinite(m["t_s"]) else 10 * DURATION
        return (
            ts
            + 100.0 * max(0.0, conv["gain"] - m["gain"]) / conv["gain"]
            + max(0.0, m["overshoot"] - overshoot_max)
        )

    best = [(float(grid["t_s"][i, j]), gx[i], gp[j]) for i, j in np.argwhere(ok)]
    best.sort()
    cands = [(x, p) for _, x, p in best[:1]]
    bounds = [(np.log(X0_RANGE[0]), np.log(X0_RANGE[1])), (0.0, PR_MAX)]
    for _, x, p in best[:starts]:
        res = minimize(
            penalised,
            [np.log(x), p],
            method="Nelder-Mead",
            bounds=bounds,
            options={"xatol": 1e-3, "fatol": 1e-3, "maxfev": 120},
        )
        cands.append((float(np.exp(res.x[0])), float(res.x[1])))
    xs, ps = np.array(cands).T
    ev = evaluate(pp, eps, "new", xs, ps, v_from, v_to)
    feas = feasible(ev, conv, overshoot_max)
    k = int(np.argmin(np.where(feas, ev["t_s"], np.inf)))
    opt = {"x0": float(xs[k]), "p_r": float(ps[k])} | {key: float(v[k]) for key, v in ev.items()}
    opt["speedup"] = conv["t_s"] / opt["t_s"]
    out["optimum"] = opt
    return out


def settling_map(
    t_l_values=(0.029, 0.058, 0.116, 0.232),
    p_r_values=MAP_PR,
    eps: float = 1.0,
    *,
    v_from: float = 0.05,
    v_to: float = 0.25,
    overshoot_max: float = 5.0,
    params: PlantParams | None = None,
    n_x0: int = 24,
) -> dict:
    """Best ``x0`` and ``t_s / t_s,conventional`` per load and back pressure (module docstring)."""
    gx = np.geomspace(*X0_RANGE, n_x0)
    rows: list[dict[str, Any]] = []
    for t_l in t_l_values:
        pp = _params(t_l, params)
        conv = _scalar(evaluate(pp, eps, "conventional", 1.0, 0.0, v_from, v_to))
        X, R = np.meshgrid(gx, np.asarray(p_r_values, float), indexing="ij")
        g = evaluate(pp, eps, "new", X, R, v_from, v_to)
        ok = feasible(g, conv, overshoot_max)
        for j, p_r in enumerate(p_r_values):
            cell: dict[str, Any] = {
                "t_l": float(t_l),
                "p_r": float(p_r),
                "conventional_t_s": conv["t_s"],
            }
            if not ok[:, j].any():
                rows.append(cell | {"x0": None, "t_s": None, "ratio": None})
                continue
            i = int(np.argmin(np.where(ok[:, j], g["t_s"][:, j], np.inf)))
            lo, hi = gx[max(i - 1, 0)], gx[min(i + 1, n_x0 - 1)]

            def f(lx, p_r=p_r, pp=pp, conv=conv):
                m = _scalar(evaluate(pp, eps, "new", np.exp(lx), p_r, v_from, v_to))
                return m["t_s"] if feasible(m, conv, overshoot_max) else 10 * DURATION

            res = minimize_scalar(
                f, bounds=(np.log(lo), np.log(hi)), method="bounded", options={"xatol": 1e-3}
            )
            x_best, t_best = float(gx[i]), float(g["t_s"][i, j])
            if res.fun < t_best:
                x_best, t_best = float(np.exp(res.x)), float(res.fun)
            rows.append(cell | {"x0": x_best, "t_s": t_best, "ratio": t_best / conv["t_s"]})
    return {
        "eps": eps,
        "v_from": v_from,
        "v_to": v_to,
        "overshoot_max": overshoot_max,
        "t_l": [float(t) for t in t_l_values],
        "p_r": [float(p) for p in p_r_values],
        "cells": rows,
    }


def plot_settling_map(data: dict, path: str) -> None:
    """``t_s / t_s,conventional`` over back pressure and load; blank where no tuning is feasible."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tl, pr = data["t_l"], data["p_r"]
    z = np.full((len(tl), len(pr)), np.nan)
    for c in data["cells"]:
        if c["ratio"] is not None:
            z[tl.index(c["t_l"]), pr.index(c["p_r"])] = c["ratio"]
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    lim = max(0.2, float(np.nanmax(np.abs(np.log2(z))))) if np.isfinite(z).any() else 1.0
    im = ax.imshow(
        np.log2(z),
        origin="lower",
        aspect="auto",
        cmap="RdBu_r",
        vmin=-lim,
        vmax=lim,
        extent=(pr[0] - 0.025, pr[-1] + 0.025, -0.5, len(tl) - 0.5),
    )
    for a in range(len(tl)):
        for b, p in enumerate(pr):
            ok = np.isfinite(z[a, b])
            txt = f"{z[a, b]:.2f}" if ok else "infeasible"
            # white on the dark ends of the colour scale, black elsewhere
            dark = ok and abs(np.log2(z[a, b])) > 0.6 * lim
            ax.text(p, a, txt, ha="center", va="center", fontsize=7, color="w" if dark else "k")
    ax.set_yticks(range(len(tl)), [f"{t:g}" for t in tl])
    ax.set_xlabel("back pressure p_r = P_r / P_s")
    ax.set_ylabel("load factor t_l")
    cb = fig.colorbar(im, ax=ax)
    cb.set_label("log2 (t_s new / t_s conventional)")
    ax.set_title(
        f"best x0 per cell: 2 % settling time of the new configuration over the "
        f"conventional's\nclosed loop eps {data['eps']:g}, step {data['v_from']:g} -> "
        f"{data['v_to']:g}, gain >= conventional's, overshoot <= {data['overshoot_max']:g} %"
        " (blue: new settles faster)",
        fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
