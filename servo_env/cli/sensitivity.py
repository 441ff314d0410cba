"""``python -m servo_env.cli.sensitivity``: how far the zone moves with each plant parameter.

From ``servo_env.analysis.sensitivity``: every parameter scaled by ``1 - d`` and ``1 + d``,
at the probe's conditions, on its tuning grid; a table (and ``--json``, ``--png``).

    python -m servo_env.cli.sensitivity --json report/sensitivity.json --png FIGURE.png
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from tqdm.auto import tqdm

from servo_env.analysis.sensitivity import (
    CONDITIONS,
    P_R_GRID,
    PARAMETERS,
    X0_GRID,
    margins,
    sensitivity,
)
from servo_env.common.fileio import atomic_write, atomic_write_text, refuse_bad_outputs


def plot(rows: list[dict], path: str) -> None:
    """Bars of each parameter's mean shift and mean regret, at ``1 - d`` and ``1 + d``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["parameter"] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
    y = np.arange(len(names))
    for ax, key, title in (
        (axes[0], "shift_mean_db", "margin misreported, mean |m_q - m_0| (dB)"),
        (axes[1], "regret_mean_db", "margin lost by the nominal choice, mean (dB)"),
    ):
        for k, (sign, colour) in enumerate(((-1, "#4477aa"), (1, "#ee6677"))):
            vals = [next(r[key] for r in rows if r["parameter"] == n and np.sign(r["d"]) == sign)
                    for n in names]  # fmt: skip
            d = next(abs(r["d"]) for r in rows)
            ax.barh(y + (k - 0.5) * 0.38, vals, 0.38, color=colour,
                    label=f"{'1 - d' if sign < 0 else '1 + d'} (d = {d:g})")  # fmt: skip
        ax.set_title(title, fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, names)
    axes[0].invert_yaxis()
    axes[1].legend(fontsize=8, loc="center right")
    fig.tight_layout()
    with atomic_write(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def main(argv=None) -> int:
    """Print the table (and write ``--json``, ``--png``); 0."""
    ap = argparse.ArgumentParser(
        prog="python -m servo_env.cli.sensitivity", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--d", type=float, default=0.2, help="relative change, in (0, 0.9]")
    ap.add_argument("--json", default=None, help="write the figures as JSON here")
    ap.add_argument("--png", default=None, help="draw the bars here")
    args = ap.parse_args(argv)
    if not (np.isfinite(args.d) and 0.0 < args.d <= 0.9):
        ap.error(f"--d must be in (0, 0.9]; got {args.d}")
    refuse_bad_outputs(ap, {"--json": args.json, "--png": args.png})
    t0 = time.perf_counter()
    nominal = margins()
    rows, per = [], {}
    for q in tqdm(PARAMETERS, desc="sensitivity", unit="parameter"):
        for d in (-args.d, args.d):
            s = sensitivity(q, d, nominal=nominal)
            rows.append(s.summary())
            per[f"{q} {d:+g}"] = {
                "shift_db": s.shift.tolist(),
                "regret_db": s.regret.tolist(),
                "best_nominal": s.best_nominal.tolist(),
                "best_true": s.best_true.tolist(),
            }
    head = ("parameter", "d", "shift mean", "max", "regret mean", "max")
    print("{:<16} {:>6} {:>11} {:>7} {:>12} {:>7}".format(*head))
    for r in rows:
        print(
            f"{r['parameter']:<16} {r['d']:>+6.2f} {r['shift_mean_db']:>11.3f} "
            f"{r['shift_max_db']:>7.3f} {r['regret_mean_db']:>12.3f} {r['regret_max_db']:>7.3f}"
        )
    seconds = time.perf_counter() - t0
    if args.json:
        doc = {
            "d": args.d,
            "conditions": [list(c) for c in CONDITIONS],
            "x0_grid": list(X0_GRID),
            "p_r_grid": list(P_R_GRID),
            "nominal_best_margin_db": nominal.reshape(len(nominal), -1).max(axis=1).tolist(),
            "rows": rows,
            "per_condition": per,
            "seconds": round(seconds, 1),
        }
        atomic_write_text(args.json, json.dumps(doc, indent=1, allow_nan=False))
    if args.png:
        plot(rows, args.png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
