"""Throughput of ServoTuning-v1: single env, native vector envs, SyncVectorEnv, side by side.

    .venv/bin/python bench/bench_env.py [--envs 64] [--seconds 1.5] [--rounds 3] [--atlas PATH]

Default settings throughout (0.1-s steps, 16 samples, reward included, random
scenarios and uniformly random actions, episodes of 200 steps reset as they end).
Measured, in alternating rounds so that load from other processes hits all alike
(the median round is reported):

* ``single``: ``gymnasium.make("servo_env/ServoTuning-v1")`` (with its TimeLimit,
  OrderEnforcing and checker wrappers), steps/s;
* ``vector``: ``gymnasium.make_vec("servo_env/ServoTuning-v1", num_envs=N)`` (the native
  ``ServoTuningVectorEnv``), env-steps/s;
* ``sb3_vecenv``: the native SB3 ``ServoTuningVecEnv``, env-steps/s;
* ``sync``: ``gymnasium.vector.SyncVectorEnv`` of N single envs, env-steps/s;
* ``vector_all_cores``: the native vector env with ``num_threads=None`` (numba's
  default thread count), not pinned;
* component costs per step: the plant (``integrator.simulate``) on states, tunings and
  conditions taken every 5 steps over 160 steps of the vector env from
  ``reset(seed=0)`` under random actions (the same workload every run), all N in
  one call and each in a call of its own (as each env of the Sync baseline
  integrates), and the reward (atlas lookup + reward function), for 1 and N envs;
* the decomposition of vector/Sync (``ratio_decomposition``).  Per env-step, let
  ``P1`` be the plant one at a time and ``Pv`` in the batch, ``S`` the Sync step
  and ``V`` the vector step, and ``s = P1 / S`` the plant's share of the Sync step.
  With ``Rp = P1 / Pv`` (the plant's batch gain) and ``Ro = (S - P1) / (V - Pv)``
  (everything else's)::

      1 / (S / V) = s / Rp + (1 - s) / Ro

  so vector/Sync lies between ``Rp`` and ``Ro``, and ``S / Pv`` (no vector overhead
  at all) bounds it from above.

Everything except ``vector_all_cores`` runs with the process pinned to one core
(``os.sched_setaffinity``), the "one core" of the targets.  Writes a markdown
table to stdout and ``bench/results/env.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np

import servo_env  # noqa: F401  (registers servo_env/ServoTuning-v1)
from servo_env.model.integrator import simulate

TARGETS = {"single": 2000.0, "vector": 10000.0, "ratio": 20.0}


def _timed(step, block, per_step):
    """A runner ``run(seconds) -> env-steps/s`` calling ``step(i)`` in blocks of ``block``."""
    state = {"i": 0}

    def run(seconds):
        n = 0
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(block):
                step(state["i"])
                state["i"] += 1
                n += per_step
        return n / (time.perf_counter() - t0)

    return run


def _single_runner(atlas):
    env = gym.make("servo_env/ServoTuning-v1", atlas=atlas)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (4096, 2)).astype(np.float32)

    def step(i):
        _, _, term, trunc, _ = env.step(acts[i % 4096])
        if term or trunc:
            env.reset()

    return _timed(step, block=50, per_step=1)


def _vector_runner(make, n_envs, sb3=False):
    env = make()
    if sb3:
        env.seed(0)
        env.reset()
    else:
        env.reset(seed=0)
    acts = np.random.default_rng(1).uniform(-1, 1, (256, n_envs, 2)).astype(np.float32)
    return _timed(lambda i: env.step(acts[i % 256]), block=5, per_step=n_envs), env


def _plant_workload(venv, n_snapshots=32, every=5):
    """``(state, prm, inp)`` of the vector env's plants every ``every`` steps of a
    random-action run from ``reset(seed=0)``: the plant's own workload, tunings and
    conditions as they come, the same in every run of the bench."""
    core = venv.unwrapped.core
    venv.reset(seed=0)
    acts = np.random.default_rng(2).uniform(-1, 1, (n_snapshots * every, core.n, 2))
    snaps = []
    for i, a in enumerate(acts.astype(np.float32)):
        venv.step(a)
        if i % every == every - 1:
            snaps.append((core.state.copy(), core.prm.copy(), core.inp.copy()))
    return snaps


def _plant_costs(core, snaps, rounds=3):
    """Microseconds per step of the plant, over ``snaps``: the batch in one call, and
    each plant in a call of its own (as each env of the Sync baseline integrates)."""
    kw = {
        "rtol": core.cfg.rtol,
        "atol": core.cfg.atol,
        "num_threads": core.cfg.num_threads,
    }  # as the env calls it
    batch, alone = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for st, prm, inp in snaps:
            simulate(st.copy(), prm, inp, core.dt_star, core.m, **kw)
        batch.append((time.perf_counter() - t0) / len(snaps) * 1e6)
        t0 = time.perf_counter()
        for st, prm, inp in snaps:
            for b in range(core.n):
                simulate(st.take([b]), prm[b : b + 1], inp[b : b + 1], core.dt_star, core.m, **kw)
        alone.append((time.perf_counter() - t0) / len(snaps) / core.n * 1e6)
    return statistics.median(batch), statistics.median(alone)


def _reward_costs(core, reps=200, sets=32):
    """Microseconds per step of the reward (atlas lookup + reward function) and of
    ``Atlas.query`` for the same points.

    Each call takes its own batch of random points over the atlas's box (``sets``
    batches, cycled), as the env's steps do: a lookup's cost is mostly reading its
    points' coefficient blocks, which stay in cache only if the points repeat.
    ``same_point_us`` is the reward with one fixed condition every call, for
    comparison (the cache-warm figure this bench reported before).
    """
    from servo_env.atlas.atlas import random_points
    from servo_env.atlas.grid import QUERY_ARGS

    n = core.n
    rng = np.random.default_rng(3)
    batches = []
    for _ in range(sets):
        pts = random_points(core.atlas, n, rng)
        batches.append(tuple(pts[k] for k in QUERY_ARGS))
    fixed = (core.x0.copy(), core.pr.copy(), *(np.full(n, v) for v in (0.2, 0.1, 0.05, 45.0)))
    travel = np.zeros(n)

    def timed(pick):
        t0 = time.perf_counter()
        for i in range(reps):
            ab = core.lookup(*pick(i))
            core.reward_fn(
                {
                    "gain_advantage": ab[:, 0],
                    "peak_margin": ab[:, 1],
                    "margin": np.minimum(ab[:, 0], ab[:, 1]),
                },
                travel,
            )
        return (time.perf_counter() - t0) / reps * 1e6

    reward = timed(lambda i: batches[i % sets])
    same = timed(lambda i: fixed)
    t0 = time.perf_counter()
    for i in range(20):
        core.atlas.query(*batches[i % sets])
    return reward, (time.perf_counter() - t0) / 20 * 1e6, same


def _component_costs(venv, single_core):
    """Per-step costs of the plant and the reward, for 1 env and for the vector env."""
    core = venv.unwrapped.core
    batch, alone = _plant_costs(core, _plant_workload(venv))
    out = {}
    for name, c, plant in (("1", single_core, alone), (str(core.n), core, batch)):
        reward, query, same = _reward_costs(c)
        out[name] = {
            "plant_us": plant,
            "reward_us": reward,
            "reward_same_point_us": same,
            "atlas_query_us": query,
        }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=1.5, help="per measurement per round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--atlas", default=None, help="atlas file (default: the shipped one)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "env.json"))
    args = ap.parse_args(argv)
    n = args.envs
    atlas = args.atlas
    all_cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    pinned = False
    if all_cpus:
        os.sched_setaffinity(0, {min(all_cpus)})
        pinned = True

    from servo_env.envs.sb3 import ServoTuningVecEnv

    single = _single_runner(atlas)
    vec, vec_env = _vector_runner(
        lambda: gym.make_vec("servo_env/ServoTuning-v1", num_envs=n, atlas=atlas), n
    )
    sb3, _ = _vector_runner(lambda: ServoTuningVecEnv(n, atlas=atlas), n, sb3=True)
    sync, _ = _vector_runner(
        lambda: gym.make_vec(
            "servo_env/ServoTuning-v1", num_envs=n, atlas=atlas, vectorization_mode="sync"
        ),
        n,
    )
    runners = {"single": single, "vector": vec, "sb3_vecenv": sb3, "sync": sync}
    for r in runners.values():  # warm-up: JIT caches, first episodes
        r(0.3)
    rounds = {k: [] for k in runners}
    for _ in range(args.rounds):
        for k, r in runners.items():
            rounds[k].append(r(args.seconds))
    res = {k: statistics.median(v) for k, v in rounds.items()}
    probe = gym.make("servo_env/ServoTuning-v1", atlas=atlas).unwrapped
    probe.reset(seed=0)
    for _ in range(5):
        probe.step(np.zeros(2))
    costs = _component_costs(vec_env, probe._core)
    if pinned:
        os.sched_setaffinity(0, all_cpus)
    allc, _ = _vector_runner(
        lambda: gym.make_vec("servo_env/ServoTuning-v1", num_envs=n, atlas=atlas, num_threads=None),
        n,
    )
    allc(0.3)
    res["vector_all_cores"] = statistics.median(allc(args.seconds) for _ in range(args.rounds))
    ratio = res["vector"] / res["sync"]
    per_env_plant = costs[str(n)]["plant_us"] / n
    single_step_us = 1e6 / res["single"]
    sync_us, vec_us = 1e6 / res["sync"], 1e6 / res["vector"]  # per env-step
    p1 = costs["1"]["plant_us"]
    decomp = {
        "plant_alone_us_per_env": p1,
        "plant_batch_us_per_env": per_env_plant,
        "sync_us_per_env": sync_us,
        "vector_us_per_env": vec_us,
        "plant_share_of_sync": p1 / sync_us,
        "plant_gain": p1 / per_env_plant,
        "rest_gain": (sync_us - p1) / (vec_us - per_env_plant),
    }
    doc = {
        "throughput": res,
        "rounds": rounds,
        "ratio_vector_over_sync": ratio,
        "ratio_vector_all_cores_over_sync": res["vector_all_cores"] / res["sync"],
        "component_us_per_step": costs,
        "amdahl_ratio_bound": sync_us / per_env_plant,
        "ratio_decomposition": decomp,
        "targets": TARGETS,
        "num_envs": n,
        "pinned_to_one_core": pinned,
        "machine": {
            "cpus": os.cpu_count(),
            "loadavg_at_end": os.getloadavg(),
            "python": platform.python_version(),
            "numba": numba.__version__,
            "numba_threads_default": numba.config.NUMBA_NUM_THREADS,
            "numpy": np.__version__,
            "gymnasium": gym.__version__,
        },
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(doc, indent=1))
    c1, cn = costs["1"], costs[str(n)]
    print(
        f"servo_env/ServoTuning-v1 throughput ({'one core' if pinned else 'unpinned'}, {n} envs, "
        f"median of {args.rounds} rounds; load avg {os.getloadavg()[0]:.2f})\n"
    )
    print("| measurement | steps/s | target |")
    print("|---|---:|---:|")
    print(f"| single env (`gym.make`) | {res['single']:,.0f} | >= 2,000 |")
    print(f"| native vector env, {n} envs (`gym.make_vec`) | {res['vector']:,.0f} | >= 10,000 |")
    print(f"| native SB3 VecEnv, {n} envs | {res['sb3_vecenv']:,.0f} | |")
    print(f"| SyncVectorEnv of {n} single envs | {res['sync']:,.0f} | |")
    print(f"| vector / Sync | {ratio:.1f}x | >= 20x |")
    print(
        f"| native vector env, {n} envs, all cores (`num_threads=None`) | "
        f"{res['vector_all_cores']:,.0f} | |"
    )
    print(f"\n| per step | 1 env | {n} envs |")
    print("|---|---:|---:|")
    print(
        f"| plant integration (`integrator.simulate`) | {c1['plant_us']:.0f} us | "
        f"{cn['plant_us']:.0f} us |"
    )
    print(
        f"| reward (atlas lookup + reward) | {c1['reward_us']:.1f} us | {cn['reward_us']:.1f} us |"
    )
    print(
        f"| (the reward, one condition every call: cache-warm) | "
        f"{c1['reward_same_point_us']:.1f} us | {cn['reward_same_point_us']:.1f} us |"
    )
    print(
        f"| (`Atlas.query`, for comparison) | {c1['atlas_query_us']:.0f} us | "
        f"{cn['atlas_query_us']:.0f} us |"
    )
    print(f"| whole step | {single_step_us:.0f} us | {n * vec_us:.0f} us |")
    print(
        f"\nAmdahl bound on vector/Sync: Sync step per env / plant per env = "
        f"{doc['amdahl_ratio_bound']:.1f}x"
    )
    share = decomp["plant_share_of_sync"]
    print(
        f"\nvector/Sync decomposed (per env-step; module docstring): plant alone "
        f"{p1:.1f} us, in the batch {per_env_plant:.1f} us, so the plant's batch gain "
        f"Rp = {decomp['plant_gain']:.1f}x; everything else {sync_us - p1:.0f} us against "
        f"{vec_us - per_env_plant:.1f} us, Ro = {decomp['rest_gain']:.1f}x; the plant is "
        f"s = {100 * share:.0f} % of the Sync step: 1 / (s / Rp + (1 - s) / Ro) = "
        f"vector / Sync = {ratio:.1f}x"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
