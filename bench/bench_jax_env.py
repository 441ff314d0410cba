"""Throughput of the JAX twin of ServoTuning-v1 beside the numba vector env.

    .venv/bin/python bench/bench_jax_env.py [--envs 64 1024 8192] [--steps 50] [--rounds 3] \
        [--all-cores]

Default settings (0.1-s steps, 16 samples, reward included, random scenarios and
uniformly random actions, episodes of 200 steps reset as they end), float64:

* ``jax``: ``servo_env.jax.make``, ``N`` envs ``vmap``-ped, ``--steps`` steps of the
  auto-resetting ``env.step`` in one ``lax.scan`` (the actions drawn inside it, the
  rewards and observations summed out of it), one compiled call; env-steps/s of that
  call, compile time apart;
* ``numba``: ``gymnasium.make_vec("servo_env/ServoTuning-v1", num_envs=N)``, the same
  number of steps, actions from numpy; env-steps/s.

Each is measured in a process of its own, both backends side by side in it:

* one core: the process pinned to one CPU with ``os.sched_setaffinity`` before JAX
  starts, XLA's intra-op pool off (``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false
  intra_op_parallelism_threads=1``), the numba env at ``num_threads=1``;
* every core (``--all-cores``): XLA made to see one CPU device per core
  (``--xla_force_host_platform_device_count``) and the batch split over them by
  ``jax.pmap`` (XLA runs one program on one thread, so one device would use one core),
  the numba env at ``num_threads=None``.

The median of ``--rounds`` rounds is reported.
Writes a markdown table to stdout and ``bench/results/jax_env.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time


def measure(envs: list[int], steps: int, rounds: int, one_core: bool) -> list[dict]:
    """Rows ``{backend, cores, envs, steps_per_s, compile_s}`` for each batch size."""
    if one_core:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    devices = 1 if one_core else len(os.sched_getaffinity(0))
    os.environ["XLA_FLAGS"] = (
        "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        if one_core
        else f"--xla_force_host_platform_device_count={devices}"
    )
    import gymnasium as gym
    import jax
    import jax.numpy as jnp
    import numpy as np

    import servo_env  # noqa: F401  (registers the numba env)
    import servo_env.jax as sj

    jax.config.update("jax_enable_x64", True)
    env, params = sj.make()
    cores = 1 if one_core else len(os.sched_getaffinity(0))
    rows = []

    def rollout_of(n: int):
        """``n`` envs, ``steps`` auto-resetting steps of random actions: one function.

        On ``devices`` devices (``pmap``), ``n / devices`` envs each, a key each.
        """
        local = n // devices

        def rollout(key, params):
            keys = jax.random.split(key, local)
            _, state = jax.vmap(env.reset_env, in_axes=(0, None))(keys, params)

            def body(carry, _):
                key, state = carry
                key, k_a, k_s = jax.random.split(key, 3)
                act = jax.random.uniform(k_a, (local, 2), jnp.float64, -1.0, 1.0)
                obs, state, reward, _, _ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                    jax.random.split(k_s, local), state, act, params
                )
                # The observation is returned too: a program that drops it lets XLA drop
                # the samples' computation, which a learner cannot do without.
                return (key, state), reward.sum() + obs.sum()

            _, total = jax.lax.scan(body, (key, state), None, length=steps)
            return total.sum()

        if devices == 1:
            return jax.jit(rollout), jax.random.key
        return jax.pmap(rollout, in_axes=(0, None)), lambda s: jax.random.split(
            jax.random.key(s), devices
        )

    for n in envs:
        if n % devices:
            raise SystemExit(f"--envs: {n} does not split over {devices} devices")
        rollout, key_of = rollout_of(n)
        t0 = time.perf_counter()
        compiled = rollout.lower(key_of(0), params).compile()
        compile_s = time.perf_counter() - t0
        rates = []
        for r in range(rounds):
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(key_of(r + 1), params))
            rates.append(n * steps / (time.perf_counter() - t0))
        rows.append(
            {
                "backend": "jax",
                "cores": cores,
                "envs": n,
                "steps_per_s": statistics.median(rates),
                "compile_s": compile_s,
            }
        )
        venv = gym.make_vec(
            "servo_env/ServoTuning-v1", num_envs=n, num_threads=1 if one_core else None
        )
        rng = np.random.default_rng(0)
        venv.reset(seed=0)
        rates = []
        for _ in range(rounds):
            acts = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
            t0 = time.perf_counter()
            for a in acts:
                venv.step(a)
            rates.append(n * steps / (time.perf_counter() - t0))
        venv.close()
        rows.append(
            {
                "backend": "numba",
                "cores": cores,
                "envs": n,
                "steps_per_s": statistics.median(rates),
                "compile_s": None,
            }
        )
    return rows


def main() -> str | None:
    """Measure, print the table and return it; write ``bench/results/jax_env.json``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, nargs="+", default=[64, 1024, 8192])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--all-cores", action="store_true", help="also measure on every core")
    ap.add_argument("--child", choices=("one", "all"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if any(n < 1 for n in args.envs) or args.steps < 1 or args.rounds < 1:
        ap.error("--envs, --steps and --rounds must be >= 1")
    if args.child:
        rows = measure(args.envs, args.steps, args.rounds, args.child == "one")
        print(json.dumps(rows))
        return None
    rows = []
    for which in ("one", "all") if args.all_cores else ("one",):
        cmd = [sys.executable, __file__, "--child", which, "--steps", str(args.steps)]
        cmd += ["--rounds", str(args.rounds), "--envs", *map(str, args.envs)]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        rows += json.loads(out.strip().splitlines()[-1])
    lines = ["| backend | cores | envs | env-steps/s | compile (s) |", "|---|---|---|---|---|"]
    for r in rows:
        c = "" if r["compile_s"] is None else f"{r['compile_s']:.1f}"
        lines.append(
            f"| {r['backend']} | {r['cores']} | {r['envs']} | {r['steps_per_s']:,.0f} | {c} |"
        )
    table = "\n".join(lines)
    print(table)
    from _report import write_result  # here: the children pin their cores before numba loads

    meta = {
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "load": os.getloadavg(),
    }
    config = {"envs": args.envs, "steps": args.steps, "rounds": args.rounds}
    write_result(
        "jax_env", {"meta": meta, "config": config | {"all_cores": args.all_cores}, "rows": rows}
    )
    return table


if __name__ == "__main__":
    main()
