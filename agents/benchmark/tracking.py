"""``python -m agents.benchmark.tracking``: the tuners of ServoTracking-v0 on held-out episodes.

Every tuner runs the same ``--episodes`` test episodes (env seeds ``SEED0 + i``,
disjoint from training's), in one native vector env per tuner, ``--sensors``
ideal or the rig's.  Per episode: the return (sum of the measured-error reward),
the mean normalised tracking error measured and true.  Reported: per tuner the
IQM and mean of the return with 95 % stratified-bootstrap intervals (rliable,
``agents.benchmark.stats.aggregate``), and paired comparisons on the same
episodes against the conventional loop and against the fixed tuning (mean
difference with a 95 % bootstrap interval, Wilcoxon signed-rank p, probability of
improvement).  Writes ``episodes.csv``, ``results.csv``, ``results.md`` and
``returns.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.baselines.tracking import NOMINAL, HeldTuning, SettlingMapOracle, settling_table
from agents.benchmark.figures import colour_map, save_figure
from agents.benchmark.report import csv_text
from agents.benchmark.stats import aggregate, paired
from servo_env.common.fileio import atomic_write_text
from servo_env.envs.tracking.envs import ServoTrackingVectorEnv

SEED0 = 7_000_000
HORIZON = 200


def run(tuner, episodes: int, env_kwargs: dict) -> dict[str, np.ndarray]:
    """Per-episode return and mean errors of ``tuner`` over the test episodes."""
    env = ServoTrackingVectorEnv(
        episodes, max_episode_steps=HORIZON, autoreset_mode="Disabled", **env_kwargs
    )
    obs, info = env.reset(seed=[SEED0 + i for i in range(episodes)])
    ret = np.zeros(episodes)
    err = np.zeros(episodes)
    err_true = np.zeros(episodes)
    for _ in range(HORIZON):
        act = tuner(env.interface, obs, info)
        obs, r, _, trunc, info = env.step(act)
        ret += r
        err += info["tracking_error"]
        err_true += info["tracking_error_true"]
    if not trunc.all():
        raise RuntimeError("episodes did not end at the horizon")
    return {"return": ret, "error": err / HORIZON, "error_true": err_true / HORIZON}


def tuners(eps: float) -> dict:
    """The benchmark's tuners: name -> (tuner, extra env options)."""
    fixed = HeldTuning(*NOMINAL)
    return {
        "conventional": (fixed, {"circuit": "conventional"}),
        "fixed": (fixed, {}),
        "settling-table": (settling_table(eps), {}),
        "settling-map-oracle": (SettlingMapOracle(eps), {}),
    }


def markdown(res: dict, stats: dict, pairs: dict, setting: str, n: int) -> str:
    """The report: definitions, per-tuner table, paired table."""
    lines = [
        f"# servo_env/ServoTracking-v0 benchmark ({setting})",
        "",
        f"{n} test episodes (env seeds {SEED0} + i), {HORIZON} steps of 0.1 s each, the "
        "velocity loop at eps 1, the scenarios' steps, square waves and sines as references.",
        "**return**: the episode's sum of rewards, each step "
        "`-mean|v_i - phi_meas| / 0.01 - 0.1 travel` (higher is better; -1 a step is a mean "
        "error of 1 % of full speed).  **error**: the episode's mean of "
        "`mean|v_i - phi| / 0.01`, measured (the tachometer through the sensor model) and "
        "true.  IQM: interquartile mean; intervals: 95 % stratified bootstrap (rliable).  "
        "`settling-map-oracle` reads the true load: a simulator's yardstick.",
        "",
        "| tuner | return IQM [95 % CI] | return mean [95 % CI] | error measured | error true |",
        "|---|---|---|---|---|",
    ]
    for k, s in stats.items():
        lines.append(
            f"| {k} | {s['iqm']:.1f} [{s['iqm_lo']:.1f}, {s['iqm_hi']:.1f}] | "
            f"{s['mean']:.1f} [{s['mean_lo']:.1f}, {s['mean_hi']:.1f}] | "
            f"{res[k]['error'].mean():.3f} | {res[k]['error_true'].mean():.3f} |"
        )
    lines += [
        "",
        "Paired on the same episodes (return of the tuner minus the other's):",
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
    fig, ax = plt.subplots(figsize=(7.5, 4))
    data = [res[k]["return"] for k in names]
    ax.boxplot(data, showfliers=False)
    rng = np.random.default_rng(0)
    for j, d in enumerate(data):
        ax.plot(
            1 + j + rng.uniform(-0.15, 0.15, len(d)), d, ".", color=colours[names[j]], alpha=0.6
        )
    ax.set_xticks(range(1, len(names) + 1), names, fontsize=8)
    ax.set_ylabel("episode return (higher: closer tracking)")
    ax.set_title(f"ServoTracking-v0, {setting}: {len(data[0])} test episodes", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def main(argv=None) -> int:
    """Run every tuner, write the report into ``--out``; 0."""
    ap = argparse.ArgumentParser(prog="python -m agents.benchmark.tracking", description=__doc__)
    ap.add_argument("--out", required=True, help="report directory")
    ap.add_argument("--episodes", type=int, default=48)
    ap.add_argument("--sensors", choices=("ideal", "rig"), default="ideal")
    args = ap.parse_args(argv)
    if not 2 <= args.episodes <= 4096:
        ap.error(f"--episodes must be in [2, 4096]; got {args.episodes}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = {} if args.sensors == "ideal" else {"sensors": "rig"}
    setting = f"{args.sensors} sensors"
    res = {}
    for name, (tuner, kw) in tuners(1.0).items():
        res[name] = run(tuner, args.episodes, {**base, **kw})
        print(f"{name}: mean return {res[name]['return'].mean():.1f}")
    stats = aggregate({k: v["return"] for k, v in res.items()})
    pairs = {
        (a, b): paired(res[a]["return"], res[b]["return"])
        for b in ("conventional", "fixed")
        for a in res
        if a != b and not (b == "fixed" and a == "conventional")
    }
    episodes = [
        {
            "tuner": k,
            "episode": i,
            "seed": SEED0 + i,
            "return": float(v["return"][i]),
            "error": float(v["error"][i]),
            "error_true": float(v["error_true"][i]),
        }
        for k, v in res.items()
        for i in range(args.episodes)
    ]
    atomic_write_text(out / "episodes.csv", csv_text(episodes))
    atomic_write_text(out / "results.csv", csv_text([{"tuner": k, **s} for k, s in stats.items()]))
    atomic_write_text(out / "results.md", markdown(res, stats, pairs, setting, args.episodes))
    atomic_write_text(
        out / "pairs.json", json.dumps({f"{a} vs {b}": p for (a, b), p in pairs.items()}, indent=1)
    )
    plot_returns(res, out / "returns.png", setting)
    print(f"wrote {out}/results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
