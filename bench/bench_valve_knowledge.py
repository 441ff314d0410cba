"""What knowing the valves exactly would earn ``zone-mpc-valves`` across the plant spread.

    .venv/bin/python bench/bench_valve_knowledge.py

The ceiling of an adaptation module (a latent of the plant estimated from the
observation history, as in rapid motor adaptation) for a tuner that plans at the
valves' factors: ``zone-mpc-valves`` run on ``make run``'s spread setting (the test
set, the rig's sensors, rate limits and relief sag, ``plant_spread="rig"``) twice, with
the factors ``(k_x, k_p)`` identified online (the shipped tuner) and with the plant's
own (``ZoneMPCController(valves="known")``, privileged), the condition identified in
both.  Paired per episode (``agents.benchmark.stats.paired``) over the whole episode
and over its first :data:`EARLY` steps (where the identification converges); beside
it, ``residual-mpc-valves``'s paired gain over ``zone-mpc-valves`` from the snapshot
(``docs/data/spread_episodes.csv``, its seeds' mean per episode).  Writes
``bench/results/valve_knowledge.json``; the findings read it.
"""

from __future__ import annotations

import csv
import os
import time
from pathlib import Path

import numpy as np
from _report import write_result

from agents.common.settings import options

ROOT = Path(__file__).resolve().parent.parent
EARLY = 20
SPREAD = options("spread")


def snapshot_rewards(policy: str) -> np.ndarray:
    """``(runs, episodes)`` episode rewards of ``policy`` in the snapshot's spread setting."""
    rows: dict[str, dict[int, float]] = {}
    with (ROOT / "docs" / "data" / "spread_episodes.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            if r["policy"] == policy:
                rows.setdefault(r["run"], {})[int(r["episode"])] = float(r["episode_reward"])
    return np.array([[v[e] for e in sorted(v)] for _, v in sorted(rows.items())])


def main() -> int:
    """Run both, write ``valve_knowledge.json``; 0."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from agents.baselines.receding import ZoneMPCController
    from agents.benchmark.rollout import episode_seeds, make_eval_env, run_policy
    from agents.benchmark.stats import paired
    from agents.common import registry, scenario_sets

    scen, _ = scenario_sets.load("test")
    kwargs = registry.spec("zone-mpc-valves", registry.TUNING).kwargs
    rewards, seconds = {}, {}
    for name, valves in (("identified", True), ("known", "known")):
        venv = make_eval_env(scen, 200, SPREAD)
        pol = ZoneMPCController(venv, **{**kwargs, "valves": valves})
        t0 = time.perf_counter()
        rec = run_policy(pol, venv, 200, desc=name, seeds=episode_seeds(range(len(scen))))
        seconds[name] = round(time.perf_counter() - t0, 1)
        rewards[name] = rec["reward"]
        print(f"{name}: mean episode reward {rec['reward'].sum(axis=1).mean():.3f}")
    known, ident = rewards["known"], rewards["identified"]
    shipped = snapshot_rewards("zone-mpc-valves")[0]
    if not np.allclose(ident.sum(axis=1), shipped, atol=1e-6):
        raise RuntimeError("zone-mpc-valves here differs from the snapshot's: not make run's")
    out: dict = {
        "episodes": len(scen),
        "early_steps": EARLY,
        "mean_identified": float(ident.sum(axis=1).mean()),
        "mean_known": float(known.sum(axis=1).mean()),
        "known_vs_identified": paired(known.sum(axis=1), ident.sum(axis=1)),
        "known_vs_identified_early": paired(
            known[:, :EARLY].sum(axis=1), ident[:, :EARLY].sum(axis=1)
        ),
        "residual_vs_identified": paired(snapshot_rewards("residual-mpc-valves"), shipped),
        "seconds": seconds,
    }
    for k in ("known_vs_identified", "known_vs_identified_early", "residual_vs_identified"):
        print(k, {q: round(float(v), 4) for q, v in out[k].items()})
    write_result("valve_knowledge", out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
