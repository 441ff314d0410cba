"""Benchmark tuning policies on a held-out scenario set of ServoTuning-v0.

    python evaluate.py --scenarios test --out report/ \\
        --policies conventional,fixed,zone-table,zone-oracle,ppo:runs/NAME/model.zip

Policies: ``conventional`` (the reference configuration itself: zone margin 0
by the zone's definition, not run), ``fixed`` (the thesis's desirable 5 turns /
100 psi, ``x0`` 0.379, ``p_r`` 0.1, held), ``zone-table`` (the thesis's method,
looked up, condition estimated from observations), ``zone-oracle`` (true
condition and full atlas), ``ALGO:PATH`` for a saved SB3 model (``ppo``,
``sac``, ``recurrentppo``).  ``--scenarios`` is ``test`` (default), ``val`` or a
scenario file.  Every policy runs the same episodes: env ``i`` on scenario ``i``,
seed ``EVAL_SEED + i`` (initial tuning, sensor noise), through one loop.

Writes ``OUT/results.md`` and ``OUT/results.csv`` (per policy and group --
nominal oil, drifting oil, all: mean episode reward, time in zone %, mean zone
margin, gain advantage and peak margin dB, worst peak excess dB, set-point
travel, each with a 95 % confidence interval over episodes), ``OUT/traces.png``
(one episode per policy) and ``OUT/tunings.png`` (the tunings chosen, over the
master graph).
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np
from scipy import stats

from agents import scenario_sets
from agents.controllers import FixedTuning, ZoneAdaptiveController, ZoneTableController
from agents.rl import ALGOS, SB3Policy

EVAL_SEED = 2026
METRICS = ("episode_reward", "time_in_zone_pct", "zone_margin_db", "gain_advantage_db",
           "peak_margin_db", "worst_peak_excess_db", "travel")
SHIPPED = Path("agents/data/ppo_default/model.zip")


def make_policy(spec: str, venv):
    if spec == "fixed":
        return FixedTuning(venv)
    if spec == "zone-table":
        return ZoneTableController(venv)
    if spec == "zone-oracle":
        return ZoneTableController(venv, oracle=True)
    if spec == "zone-adaptive":
        return ZoneAdaptiveController(venv)
    algo, _, path = spec.partition(":")
    if algo in ALGOS and path:
        return SB3Policy.load(path)
    raise ValueError(f"unknown policy {spec!r}: use conventional, fixed, zone-table, "
                     f"zone-oracle or ALGO:PATH with ALGO in {ALGOS}")


def make_eval_env(scenarios, horizon: int, env_kwargs: dict | None = None):
    """The vector env of the benchmark: env ``i`` runs scenario ``i`` for ``horizon`` steps."""
    from servo_env.sb3_vec_env import ServoTuningVecEnv

    return ServoTuningVecEnv(num_envs=len(scenarios), max_episode_steps=horizon,
                             scenarios=scenarios, **(env_kwargs or {}))


def run_policy(policy, venv, horizon: int) -> dict:
    """Run ``policy`` on ``venv`` (``make_eval_env``) for ``horizon`` steps from a fresh reset;
    per-step arrays ``(n, horizon)``."""
    n = venv.num_envs
    venv.seed(EVAL_SEED)
    venv.set_options([{"scenario": i} for i in range(n)])
    obs = venv.reset()
    observe = getattr(policy, "observe_infos", None)
    if observe:
        observe(venv.reset_infos)
    keys = ("reward", "in_zone", "zone_margin_db", "gain_advantage_db", "peak_margin_db",
            "travel", "x0", "p_r", "v_off", "v_amp", "t_l", "temperature", "est_v_off",
            "est_v_amp", "est_t_l")
    rec = {k: np.full((n, horizon), np.nan) for k in keys}
    rec["phi"] = np.zeros((n, horizon, venv.config.n_samples))
    rec["cmd"] = np.zeros((n, horizon, venv.config.n_samples))
    starts = np.ones(n, dtype=bool)
    state = None
    for k in range(horizon):
        act, state = policy.predict(obs, state=state, episode_start=starts, deterministic=True)
        est = getattr(policy, "last_estimate", None)
        obs, reward, dones, infos = venv.step(act)
        starts = dones
        rec["reward"][:, k] = reward
        for name in ("in_zone", "zone_margin_db", "gain_advantage_db", "peak_margin_db",
                     "travel"):
            rec[name][:, k] = [i[name] for i in infos]
        for name in ("x0", "p_r"):
            rec[name][:, k] = [i["tuning"][name] for i in infos]
        for name in ("v_off", "v_amp", "t_l", "temperature"):
            rec[name][:, k] = [i["condition"][name] for i in infos]
        if est is not None and "t_l" in est and not getattr(policy, "oracle", False):
            for name in ("v_off", "v_amp", "t_l"):
                rec[f"est_{name}"][:, k] = est[name]
        core = venv.core
        rec["phi"][:, k] = core.readings[:, :, 0]
        rec["cmd"][:, k] = core.cmd
        if observe:
            observe(infos)
    return rec


def episode_metrics(rec: dict) -> dict:
    """Per-episode metrics (arrays ``(n,)``)."""
    return {
        "episode_reward": rec["reward"].sum(axis=1),
        "time_in_zone_pct": 100.0 * rec["in_zone"].mean(axis=1),
        "zone_margin_db": rec["zone_margin_db"].mean(axis=1),
        "gain_advantage_db": rec["gain_advantage_db"].mean(axis=1),
        "peak_margin_db": rec["peak_margin_db"].mean(axis=1),
        "worst_peak_excess_db": np.maximum(0.0, -rec["peak_margin_db"]).max(axis=1),
        "travel": rec["travel"].sum(axis=1),
    }


def conventional_metrics(n: int) -> dict:
    """The reference itself: on the zone's boundary by definition (``G = G_c``, ``P = P_c``)."""
    z = np.zeros(n)
    return {"episode_reward": z, "time_in_zone_pct": np.full(n, 100.0), "zone_margin_db": z,
            "gain_advantage_db": z, "peak_margin_db": z, "worst_peak_excess_db": z, "travel": z}


def ci95(x: np.ndarray) -> tuple[float, float]:
    """Mean and the half-width of its 95 % Student-t confidence interval."""
    x = np.asarray(x, float)
    if len(x) < 2 or np.all(x == x[0]):
        return float(np.mean(x)), 0.0
    return float(np.mean(x)), float(stats.t.ppf(0.975, len(x) - 1) * stats.sem(x))


def summarise(per_policy: dict, groups: list[str]) -> list[dict]:
    rows = []
    g = np.array(groups)
    for name, m in per_policy.items():
        for group in ("nominal", "drift", "all"):
            sel = np.ones(len(g), bool) if group == "all" else g == group
            if not sel.any():
                continue
            row = {"policy": name, "group": group, "episodes": int(sel.sum())}
            for k in METRICS:
                mean, half = ci95(m[k][sel])
                row[k], row[f"{k}_ci95"] = round(mean, 4), round(half, 4)
            rows.append(row)
    return rows


BASELINES = ("conventional", "fixed", "zone-table", "zone-oracle")


def verdicts(rows: list[dict], ref: str = "zone-table") -> list[str]:
    """The benchmark's question, answered per learned policy and group, in words."""
    by = {(r["policy"], r["group"]): r for r in rows}
    out = []
    for (pol, group), r in by.items():
        base = by.get((ref, group))
        if pol in BASELINES or base is None:
            continue
        parts = []
        for k, unit in (("time_in_zone_pct", " %"), ("zone_margin_db", " dB")):
            a, b = r[k], base[k]
            word = "higher" if a > b else ("equal" if a == b else "LOWER")
            # Overlapping 95 % intervals: the difference is not significant.
            sig = abs(a - b) > r[k + "_ci95"] + base[k + "_ci95"]
            parts.append(f"{k} {a:.2f}{unit} vs {b:.2f}{unit} ({word}"
                         f"{'' if sig else ', within the confidence intervals'})")
        out.append(f"{pol} vs {ref}, {group}: " + "; ".join(parts))
    return out


def write_tables(rows: list[dict], out: Path, notes: list[str]) -> None:
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    heads = ["policy", "group", "n", "episode reward", "time in zone %", "zone margin dB",
             "gain adv. dB", "peak margin dB", "worst peak excess dB", "travel"]
    lines = ["# ServoTuning-v0 benchmark", "", "Mean +- 95 % CI over episodes.", "",
             "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = [r["policy"], r["group"], str(r["episodes"])]
        cells += [f"{r[k]:.2f} +- {r[k + '_ci95']:.2f}" for k in METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", *notes, ""]
    (out / "results.md").write_text("\n".join(lines))


def plot_traces(recs: dict, episode: int, path: Path, dt: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    any_rec = next(iter(recs.values()))
    t = dt * np.arange(1, any_rec["reward"].shape[1] + 1)
    fig, ax = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    c = any_rec
    ax[0].plot(t, c["v_off"][episode], label="v_off")
    ax[0].plot(t, c["v_amp"][episode], label="v_amp")
    ax[0].plot(t, c["t_l"][episode], label="t_l")
    a2 = ax[0].twinx()
    a2.plot(t, c["temperature"][episode], "k--", lw=0.8, label="oil degC")
    a2.set_ylabel("oil temperature [degC]")
    ax[0].legend(loc="upper left", fontsize=7)
    ax[0].set_ylabel("condition")
    m = c["phi"].shape[2]
    ts = (np.arange(len(t) * m) + 1) * dt / m
    ax[1].plot(ts, c["cmd"][episode].ravel(), lw=0.6, color="gray", label="command v_i")
    for name, r in recs.items():
        ax[1].plot(ts, r["phi"][episode].ravel(), lw=0.6, label=f"phi ({name})")
        ax[2].plot(t, r["x0"][episode], label=name)
        ax[3].plot(t, r["p_r"][episode], label=name)
        ax[4].plot(t, r["zone_margin_db"][episode], label=name)
    ax[1].set_ylabel("speed, command")
    ax[1].legend(fontsize=6, ncol=3)
    ax[2].set_ylabel("x0")
    ax[2].set_yscale("log")
    ax[3].set_ylabel("p_r")
    ax[4].set_ylabel("zone margin [dB]")
    ax[4].axhline(0, color="k", lw=0.8)
    ax[4].set_ylim(-6, 3)
    ax[4].set_xlabel("time [s]")
    ax[2].legend(fontsize=7, ncol=3)
    fig.suptitle(f"episode {episode}: every policy on the same scenario", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_tunings(recs: dict, path: Path) -> None:
    """The tunings each policy chose, over the master graph of the thesis's standard input."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from servo_env.zone import find_zone

    z = find_zone(0.15, 0.1, 0.058, np.linspace(0, 0.5, 11), x0_range=(0.05, 1.5))
    fig, ax = plt.subplots(figsize=(7, 5))
    p_r = np.array(z.p_r)
    lo = np.array([np.nan if v is None else v for v in z.lower])
    up = np.array([1.5 if v is None else v for v in z.upper])
    ex = np.array(z.exists)
    ax.fill_between(p_r, np.where(ex, lo, np.nan), np.where(ex, up, np.nan), color="tab:green",
                    alpha=0.25, label="zone at 0.15 + 0.1 sin, t_l 0.058, 45 degC")
    rng = np.random.default_rng(0)
    for name, r in recs.items():
        x, p = r["x0"].ravel(), r["p_r"].ravel()
        k = rng.choice(len(x), min(len(x), 1500), replace=False)
        ax.scatter(p[k] + rng.normal(0, 0.002, len(k)), x[k], s=4, alpha=0.4, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("p_r")
    ax.set_ylabel("x0")
    ax.set_title("tunings chosen on the test set (conditions vary; the zone drawn is the "
                 "thesis's)", fontsize=8)
    ax.legend(fontsize=7, markerscale=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Benchmark tuning policies on ServoTuning-v0.")
    ap.add_argument("--policies", default=f"conventional,fixed,zone-table,zone-adaptive,"
                                          f"zone-oracle,ppo:{SHIPPED}")
    ap.add_argument("--scenarios", default="test")
    ap.add_argument("--out", default="report")
    ap.add_argument("--horizon", type=int, default=200)
    ap.add_argument("--episode", type=int, default=None, help="episode drawn in traces.png")
    args = ap.parse_args(argv)
    if args.horizon < 1:
        ap.error("--horizon must be >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scen, groups = scenario_sets.load(args.scenarios)
    specs = [s.strip() for s in args.policies.split(",") if s.strip()]
    metrics, recs, notes, seconds = {}, {}, [], {}
    from tqdm.auto import tqdm

    for spec in tqdm(specs, desc="policies"):
        name = spec.split(":")[0] if ":" in spec else spec
        if spec == "conventional":
            metrics[name] = conventional_metrics(len(scen))
            continue
        t0 = time.perf_counter()
        venv = make_eval_env(scen, args.horizon)
        rec = run_policy(make_policy(spec, venv), venv, args.horizon)
        seconds[name] = round(time.perf_counter() - t0, 1)
        recs[name] = rec
        metrics[name] = episode_metrics(rec)
        if np.isfinite(rec["est_t_l"]).any():
            err = {k: float(np.nanmean(np.abs(rec[f"est_{k}"] - rec[k])))
                   for k in ("v_off", "v_amp", "t_l")}
            notes.append(f"{name} condition estimator, mean |error| over all steps: " +
                         ", ".join(f"{k} {v:.4f}" for k, v in err.items()))
    rows = summarise(metrics, groups)
    notes.extend(verdicts(rows))
    notes.insert(0, "conventional: the reference configuration; by the zone's definition its "
                    "margins are 0 and it sits on the zone's boundary (counted in zone).")
    notes.append("seconds per policy: " + json.dumps(seconds))
    write_tables(rows, out, notes)
    if recs:
        ep = args.episode if args.episode is not None else (
            groups.index("drift") if "drift" in groups else 0)
        plot_traces(recs, ep, out / "traces.png", 0.1)
        plot_tunings(recs, out / "tunings.png")
    print((out / "results.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
