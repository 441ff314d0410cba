"""JAX PPO (``agents.learning.jax_ppo``) against SB3's ``ppo``: steps/s and time to its level.

    OMP_NUM_THREADS=1 XLA_FLAGS=--xla_force_host_platform_device_count=1 taskset -c 1 \\
        .venv/bin/python -m agents.learning.jax_ppo --seed 1 --out runs/jax_ppo_s1 --no-progress
    .venv/bin/python -m agents.benchmark.evaluate --no-figures --out runs/jax_ppo_eval \
        --policies jax-ppo.s1=jax:runs/jax_ppo_s1/policy.npz,ppo.s1=ppo:agents/data/ppo/s1/model.zip
    .venv/bin/python bench/bench_jax_ppo.py --run runs/jax_ppo_s1 [--sb3 agents/data/ppo/s1] \
        [--eval runs/jax_ppo_eval]

Reads a finished ``jax_ppo`` run (``train_stats.json``, ``validation.json``: each
validation's steps and wall time since the start, compile included) and SB3's shipped run
(``train_stats.json``, ``evaluations.npz``; its validations carry steps, not times, so an
SB3 validation's time is its steps over the run's mean steps/s).  The level is SB3's
last validation return; for each run, the first validation at or above it (and at or
above 95 % of it) and its wall time; the JAX curve's differences from SB3's nearest
validations from ``FROM`` steps on; the last return of each of SB3's shipped seeds
(``SB3/../s*``).  Both validate the same way (``servo-train``'s 16
validation scenarios, the numba env, deterministic actions).

``--eval DIR``: an ``evaluate.py`` output of both policies on the test scenarios, whose
``all`` rows are kept beside.  Writes a markdown table to stdout and
``bench/results/jax_ppo.json``.

``--seeds RUN [RUN ...]``, instead of ``--run``: more seeds of the same recipe (folders
named ``..._sK``, their row ``jax-ppo-sK`` in ``--eval``'s results), each
summarised against the same SB3 run (its last and best validation return, its wall time
and steps/s, when it first reached 95 % of SB3's level) and, with ``--eval``, its row
``jax-ppo.sK`` of the test scenarios; written to ``bench/results/jax_ppo_seeds.json``.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
from _report import write_result

LEVELS = (1.0, 0.95)  # of SB3's last validation return
FROM = 250_000  # steps from which the two curves are compared (the first few climb steeply)


def first_at(steps, seconds, returns, level: float) -> dict | None:
    """The first validation with a return ``>= level``: its steps, seconds and return."""
    for s, t, r in zip(steps, seconds, returns, strict=True):
        if r >= level:
            return {"steps": int(s), "seconds": float(t), "return": float(r)}
    return None


def summarise(run: Path, sb3: Path) -> dict:
    """The comparison of the module docstring, as a flat dict of figures."""
    js = json.loads((run / "train_stats.json").read_text())
    rows = json.loads((run / "validation.json").read_text())
    ss = json.loads((sb3 / "train_stats.json").read_text())
    with np.load(sb3 / "evaluations.npz") as z:
        s_steps = z["timesteps"]
        s_ret = z["results"].mean(axis=1)
    s_sec = s_steps / ss["steps_per_second"]
    j_steps = [r["timesteps"] for r in rows]
    j_sec = [r["seconds"] for r in rows]
    j_ret = [r["validation_return"] for r in rows]
    loads = [r["load_1min"] for r in rows if "load_1min" in r]
    level = float(s_ret[-1])
    # JAX's validations against SB3's nearest (both every ~50,000 steps), past the start
    near = [int(np.argmin(np.abs(s_steps - t))) for t in j_steps]
    diff = [r - float(s_ret[i]) for r, i, t in zip(j_ret, near, j_steps, strict=True) if t >= FROM]
    seeds = []
    for other in sorted(sb3.parent.glob("s[0-9]*")):
        if (other / "evaluations.npz").is_file():
            with np.load(other / "evaluations.npz") as z:
                seeds.append(float(z["results"].mean(axis=1)[-1]))
    out: dict = {
        "run": str(run),
        "sb3_run": str(sb3),
        "sb3_level": level,
        "sb3_seconds": ss["seconds"],
        "sb3_timesteps": ss["timesteps"],
        "sb3_steps_per_s": ss["steps_per_second"],
        "jax_seconds": js["seconds"],
        "jax_compile_seconds": js["compile_seconds"],
        "jax_timesteps": js["timesteps"],
        "jax_steps_per_s": js["steps_per_second"],
        "jax_n_envs": js["n_envs"],
        "jax_last_return": j_ret[-1],
        "jax_best_return": max(j_ret),
        "steps_per_s_ratio": js["steps_per_second"] / ss["steps_per_second"],
        "wall_time_ratio": js["seconds"] / ss["seconds"],
        "jax_load_1min": [min(loads), max(loads)] if loads else None,
        "curve_from_steps": FROM,
        "curve_diff": {
            "median": float(np.median(diff)),
            "min": float(np.min(diff)),
            "max": float(np.max(diff)),
        },
        "sb3_seeds_last_return": seeds,
    }
    for f in LEVELS:
        tag = f"{round(100 * f)}"
        s = first_at(s_steps, s_sec, s_ret, f * level)
        j = first_at(j_steps, j_sec, j_ret, f * level)
        out[f"sb3_to_{tag}"] = s
        out[f"jax_to_{tag}"] = j
        out[f"time_ratio_to_{tag}"] = j["seconds"] / s["seconds"] if s and j else None
    return out


def test_rows(path: Path) -> dict:
    """``results.csv``'s ``all`` rows by policy: episodes, reward, time in zone, margin."""
    import csv

    keys = ("episodes", "episode_reward", "episode_reward_ci95", "time_in_zone_pct")
    keys += ("time_in_zone_pct_ci95", "zone_margin_db", "zone_margin_db_ci95")
    with path.open(newline="") as f:
        return {
            r["policy"]: {k: float(r[k]) for k in keys}
            for r in csv.DictReader(f)
            if r["group"] == "all"
        }


def table(doc: dict) -> str:
    """The markdown table of :func:`summarise`'s figures."""

    def reached(x):
        return f"{x['seconds']:,.0f} s ({x['steps']:,} steps)" if x else "not reached"

    lines = [
        "| | SB3 `ppo` (s1) | JAX PPO |",
        "|---|---:|---:|",
        f"| env steps | {doc['sb3_timesteps']:,} | {doc['jax_timesteps']:,} |",
        f"| wall time | {doc['sb3_seconds']:,.0f} s | {doc['jax_seconds']:,.0f} s "
        f"(compile {doc['jax_compile_seconds']:.0f} s) |",
        f"| steps/s | {doc['sb3_steps_per_s']:,.0f} | {doc['jax_steps_per_s']:,.0f} |",
        f"| last validation return | {doc['sb3_level']:.2f} | {doc['jax_last_return']:.2f} |",
        f"| best validation return | | {doc['jax_best_return']:.2f} |",
    ]
    for f in LEVELS:
        tag = f"{round(100 * f)}"
        lines.append(
            f"| first at {tag} % of SB3's last ({f * doc['sb3_level']:.2f}) | "
            f"{reached(doc[f'sb3_to_{tag}'])} | {reached(doc[f'jax_to_{tag}'])} |"
        )
    return "\n".join(lines)


def seed_row(run: Path, sb3: Path, tests: dict | None) -> dict:
    """One more seed's figures (``--seeds``): a subset of :func:`summarise`'s, and its test row."""
    doc = summarise(run, sb3)
    # the run's folder name ends in its seed (runs/jax_ppo_sK), as the benchmark's label
    found = re.search(r"s(\d+)$", run.name)
    seed = int(found[1]) if found else None
    keep = ("jax_seconds", "jax_steps_per_s", "jax_last_return", "jax_best_return", "jax_to_95")
    row = {"run": str(run), "seed": seed, **{k: doc[k] for k in keep}}
    if tests is not None:
        row["test"] = tests.get(f"jax-ppo-s{seed}")  # a label that pools with no other
    return row


def main(argv=None) -> int:
    """Summarise, print the table, write ``bench/results/jax_ppo.json``; 0 (2: bad run)."""
    ap = argparse.ArgumentParser(description=__doc__)
    runs = ap.add_mutually_exclusive_group(required=True)
    runs.add_argument("--run", type=Path, help="a finished jax_ppo run folder")
    runs.add_argument("--seeds", nargs="+", type=Path, help="more finished runs of the recipe")
    ap.add_argument("--sb3", default=Path("agents/data/ppo/s1"), type=Path)
    ap.add_argument("--conditions", default=None, help="how the run was made, kept verbatim")
    ap.add_argument(
        "--eval",
        type=Path,
        default=None,
        help="an evaluate.py --out of the two policies on the test scenarios: its 'all' rows",
    )
    args = ap.parse_args(argv)
    jax_runs = args.seeds or [args.run]
    checks = [(r, ("train_stats.json", "validation.json")) for r in jax_runs]
    for folder, names in (*checks, (args.sb3, ("train_stats.json", "evaluations.npz"))):
        missing = [n for n in names if not (folder / n).is_file()]
        if missing:
            ap.error(f"{folder}: no {', '.join(missing)} (not a finished run)")
    if args.seeds:
        tests = test_rows(args.eval / "results.csv") if args.eval else None
        rows = [seed_row(r, args.sb3, tests) for r in args.seeds]
        for r in rows:
            print(
                f"seed {r['seed']}: last {r['jax_last_return']:.2f}, best "
                f"{r['jax_best_return']:.2f}, {r['jax_seconds']:,.0f} s"
            )
        doc = {"sb3_run": str(args.sb3), "seeds": rows}
        if args.conditions:
            doc["conditions"] = args.conditions
        print(f"wrote {write_result('jax_ppo_seeds', doc)}")
        return 0
    doc = summarise(args.run, args.sb3)
    if args.conditions:
        doc["conditions"] = args.conditions
    if args.eval:
        doc["test"] = test_rows(args.eval / "results.csv")
    print(table(doc))
    print(f"wrote {write_result('jax_ppo', doc)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
