"""``python -m agents.benchmark.tracking``: the tuners of ServoTracking-v0 on held-out episodes.

Every tuner runs the same ``--episodes`` test episodes (env seeds ``TEST_SEED0 + i``,
disjoint from training's and validation's: ``agents.common.tracking_episodes``), in
one vector env per tuner, ``--sensors`` ideal or the rig's.  Per episode: the return
(sum of the measured-error reward), the mean normalised tracking error measured and
true.  The tuners: the conventional loop, ``fixed``, ``best-fixed``, the settling
tables (``agents.baselines.tracking``), every ``--learned`` policy (default: the five
shipped PPO seeds, pooled as one tuner ``ppo``), and the yardstick ``held-hindsight``:
per episode, the best return of any held tuning of the grid on that very episode
(privileged twice over: it knows the episode and its outcome; a time-varying tuner
may beat it).

Reported: per tuner the IQM and mean of the return with 95 % stratified-bootstrap
intervals (rliable, ``agents.benchmark.stats.aggregate``; a pooled learned tuner is
``(seeds, episodes)``); the **gap closed**, ``(R - R_best-fixed) / (R_hindsight -
R_best-fixed)`` of the mean returns; and paired comparisons on the same episodes
against the conventional loop and against ``best-fixed`` (mean difference with a 95 %
bootstrap interval, Wilcoxon signed-rank p, probability of improvement).  Writes
``episodes.csv``, ``results.csv``, ``results.md``, ``pairs.json`` and ``returns.png``
into ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.baselines.tracking import (
    NOMINAL,
    HeldTuning,
    IdentifiedSettlingMap,
    SettlingMapOracle,
    best_fixed,
    grid_returns,
    settling_table,
)
from agents.benchmark.figures import colour_map, save_figure
from agents.benchmark.report import csv_text
from agents.benchmark.stats import aggregate, paired
from agents.common.tracking_episodes import HORIZON, TEST_SEED0, run_policy, run_tuner
from servo_env.common.fileio import atomic_write_text

SEED0 = TEST_SEED0
LEARNED = ""  # the shipped seeds: set when they land
YARDSTICK = "held-hindsight"
PRIVILEGED = ("settling-map-oracle", YARDSTICK)


def run(tuner, episodes: int, env_kwargs: dict) -> dict[str, np.ndarray]:
    """Per-episode return and mean errors of ``tuner`` over the test episodes."""
    return run_tuner(tuner, range(SEED0, SEED0 + episodes), env_kwargs)


def tuners(eps: float, env_kwargs: dict) -> dict:
    """The benchmark's non-learned tuners: name -> (tuner, extra env options)."""
    fixed = HeldTuning(*NOMINAL)
    return {
        "conventional": (fixed, {"circuit": "conventional"}),
        "fixed": (fixed, {}),
        "best-fixed": (best_fixed(env_kwargs), {}),
        "settling-table": (settling_table(eps), {}),
        "settling-map-identified": (IdentifiedSettlingMap(eps), {}),
        "settling-map-oracle": (SettlingMapOracle(eps), {}),
    }


def learned(spec: str, episodes: int, env_kwargs: dict) -> dict[str, dict[str, np.ndarray]]:
    """``NAME=PATH,...`` run on the test episodes; names ``X.sK`` pool into ``X``.

    A pooled tuner's arrays are ``(seeds, episodes)``.
    """
    from agents.learning.rl import LearnedPolicy
    from servo_env import TRACKING_ID

    runs: dict[str, list] = {}
    for item in filter(None, spec.split(",")):
        name, _, path = item.partition("=")
        pol = LearnedPolicy.load(path, "ppo", env_id=TRACKING_ID)
        rec = run_policy(pol, SEED0, episodes, env_kwargs)
        print(f"{name}: mean return {rec['return'].mean():.1f}")
        runs.setdefault(name.split(".s")[0], []).append(rec)
    return {k: {q: np.stack([r[q] for r in v]) for q in v[0]} for k, v in runs.items()}


def hindsight(episodes: int, env_kwargs: dict) -> dict[str, np.ndarray]:
    """Per test episode, the record of the grid's held tuning with the best return there."""
    seeds = list(range(SEED0, SEED0 + episodes))
    from agents.baselines.tracking import GRID

    ret = grid_returns(seeds, env_kwargs)
    best = ret.argmax(axis=0)
    x0, p_r = np.asarray(GRID, float)[best].T
    return run_tuner(HeldTuning(x0, p_r), seeds, env_kwargs)


def gap_closed(res: dict) -> dict[str, float]:
    """``(R - R_best-fixed) / (R_hindsight - R_best-fixed)`` of the mean returns, per tuner."""
    lo = float(np.mean(res["best-fixed"]["return"]))
    hi = float(np.mean(res[YARDSTICK]["return"]))
    return {k: (float(np.mean(v["return"])) - lo) / (hi - lo) for k, v in res.items()}


def markdown(res: dict, stats: dict, pairs: dict, setting: str, n: int) -> str:
    """The report: definitions, per-tuner table, paired table."""
    gap = gap_closed(res)
    lines = [
        f"# servo_env/ServoTracking-v0 benchmark ({setting})",
        "",
        f"{n} test episodes (env seeds {SEED0} + i), {HORIZON} steps of 0.1 s each, the "
        "velocity loop at eps 1, the scenarios' steps, square waves and sines as references.",
        "**return**: the episode's sum of rewards, each step "
        "`-mean|v_i - phi_meas| / 0.01 - 0.1 travel` (higher is better; -1 a step is a mean "
        "error of 1 % of full speed).  **error**: the episode's mean of "
        "`mean|v_i - phi| / 0.01`, measured (the tachometer through the sensor model) and "
        "true.  **gap closed**: `(R - R_best-fixed) / (R_held-hindsight - R_best-fixed)` "
        "of the mean returns.  IQM: interquartile mean; intervals: 95 % stratified "
        "bootstrap (rliable), over seeds x episodes for a learned tuner.  "
        "`settling-map-oracle` reads the true load and `held-hindsight` takes, per "
        "episode, the grid's best held tuning on that episode: yardsticks, not tuners.",
        "",
        "| tuner | runs | return IQM [95 % CI] | return mean [95 % CI] | gap closed | "
        "error measured | error true |",
        "|---|---|---|---|---|---|---|",
    ]
    for k, s in stats.items():
        runs = np.atleast_2d(res[k]["return"]).shape[0]
        lines.append(
            f"| {k} | {runs} | {s['iqm']:.1f} [{s['iqm_lo']:.1f}, {s['iqm_hi']:.1f}] | "
            f"{s['mean']:.1f} [{s['mean_lo']:.1f}, {s['mean_hi']:.1f}] | {gap[k]:.2f} | "
            f"{res[k]['error'].mean():.3f} | {res[k]['error_true'].mean():.3f} |"
        )
    lines += [
        "",
        "Paired on the same episodes (return of the tuner minus the other's; a learned "
        "tuner's return per episode is its seeds' mean):",
        "",
        "| tuner | against | mean diff [95 % CI] | Wilcoxon p | P(better) | wins/ties/losses |",
        "|---|---|---|---|---|---|",
    ]
    for (a, b), p in pairs.items():
        lines.append(
            f"| {a} | {b} | {p['diff']:.1f} [{p['diff_lo']:.1f}, {p['diff_hi']:.1f}] | "
            f"{p['p_wilcoxon']:.2g} | {p['prob_improvement']:.2f} | "
            f"{p['wins']}/{p['ties']}/{p['losses']} |"
        )
    return "\n".join(lines) + "\n"


def plot_returns(res: dict, path: Path, setting: str) -> None:
    """Episode returns per tuner: a box and the episodes, one colour per tuner."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(res)
    colours = colour_map(names)
    fig, ax = plt.subplots(figsize=(9, 4.2))
    # a learned tuner's box is over its seeds' mean per episode, as its paired tests
    data = [np.atleast_2d(res[k]["return"]).mean(axis=0) for k in names]
    ax.boxplot(data, showfliers=False)
    rng = np.random.default_rng(0)
    for j, d in enumerate(data):
        ax.plot(
            1 + j + rng.uniform(-0.15, 0.15, len(d)), d, ".", color=colours[names[j]], alpha=0.6
        )
    ax.set_xticks(range(1, len(names) + 1), names, fontsize=7, rotation=20, ha="right")
    ax.set_ylabel("episode return (higher: closer tracking)")
    ax.set_title(f"ServoTracking-v0, {setting}: {len(data[0])} test episodes", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def episode_rows(res: dict) -> list[dict]:
    """``episodes.csv``: one row per tuner, run (a learned tuner's seed) and episode."""
    rows = []
    for k, v in res.items():
        ret, err, err_true = (np.atleast_2d(v[q]) for q in ("return", "error", "error_true"))
        for r in range(ret.shape[0]):
            for i in range(ret.shape[1]):
                rows.append(
                    {
                        "tuner": k,
                        "run": r,
                        "episode": i,
                        "seed": SEED0 + i,
                        "return": float(ret[r, i]),
                        "error": float(err[r, i]),
                        "error_true": float(err_true[r, i]),
                    }
                )
    return rows


def main(argv=None) -> int:
    """Run every tuner, write the report into ``--out``; 0."""
    ap = argparse.ArgumentParser(prog="python -m agents.benchmark.tracking", description=__doc__)
    ap.add_argument("--out", required=True, help="report directory")
    ap.add_argument("--episodes", type=int, default=48)
    ap.add_argument("--sensors", choices=("ideal", "rig"), default="ideal")
    ap.add_argument(
        "--learned",
        default=LEARNED,
        help="NAME=PATH,... of ServoTracking PPO models (NAME.sK pools seeds into NAME); "
        "'' for none (default: the five shipped seeds)",
    )
    args = ap.parse_args(argv)
    if not 2 <= args.episodes <= 4096:
        ap.error(f"--episodes must be in [2, 4096]; got {args.episodes}")
    for item in filter(None, args.learned.split(",")):
        name, eq, path = item.partition("=")
        if not (name and eq and Path(path).is_file()):
            ap.error(f"--learned: {item!r} is not NAME=PATH of an existing model file")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = {} if args.sensors == "ideal" else {"sensors": "rig"}
    setting = f"{args.sensors} sensors"
    res = {}
    for name, (tuner, kw) in tuners(1.0, base).items():
        res[name] = run(tuner, args.episodes, {**base, **kw})
        print(f"{name}: mean return {res[name]['return'].mean():.1f}")
    res.update(learned(args.learned, args.episodes, base))
    res[YARDSTICK] = hindsight(args.episodes, base)
    stats = aggregate({k: v["return"] for k, v in res.items()})
    against = ("conventional", "best-fixed")
    pairs = {
        (a, b): paired(res[a]["return"], res[b]["return"])
        for b in against
        for a in res
        if a != b and a not in PRIVILEGED and not (a in against and b == "best-fixed")
    }
    atomic_write_text(out / "episodes.csv", csv_text(episode_rows(res)))
    gap = gap_closed(res)
    atomic_write_text(
        out / "results.csv",
        csv_text([{"tuner": k, **s, "gap_closed": gap[k]} for k, s in stats.items()]),
    )
    atomic_write_text(out / "results.md", markdown(res, stats, pairs, setting, args.episodes))
    atomic_write_text(
        out / "pairs.json", json.dumps({f"{a} vs {b}": p for (a, b), p in pairs.items()}, indent=1)
    )
    plot_returns(res, out / "returns.png", setting)
    print(f"wrote {out}/results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
