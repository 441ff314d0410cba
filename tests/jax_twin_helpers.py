"""The same episodes in the numba env and its JAX twin, side by side.

:func:`agreement` runs the numba core (``envs.tuning_core.TuningCore``, the one behind
every numba env) on test scenarios with the actions of ``zone-oracle`` and of a random
policy, in the ideal and the realistic setting, recording each step's actions and
sensor noise; then runs the JAX twin on the same scenarios, initial set-points, shaft
angles, actions and noise, all episodes as one ``vmap`` over a ``lax.scan``, and
returns the largest differences.  The noise is the numba env's own: a recording
sensor model draws each step's standard normals from a clone of each environment's
generator (``envs.pending.clone_generator``) before the real draw, which it leaves
alone, so the numba env runs exactly as it always does.

By hand, all 48 test scenarios, the figures written for ``docs/jax.md``
(``bench/_report.py``'s ``write_result``: with the date and the machine)::

    python tests/jax_twin_helpers.py --scenarios 48 --json bench/results/jax_agreement.json
    python tests/jax_twin_helpers.py --scenarios 8 --dtype float32 \\
        --json bench/results/jax_agreement_float32.json
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

from agents.common.settings import options

REALISTIC = options("realistic")
SETTINGS = {"ideal": {}, "realistic": REALISTIC}
# The EnvParams fields that differ between the settings (vmapped); the rest are shared.
PER_SETTING = ("relief_sag", "step_limits", "rate_limited", "noise_scale", "ripple")


def _recording_sensors(core):
    """Swap ``core.sensors`` for one that also records each call's angle and noise."""
    from servo_env.envs.pending import clone_generator
    from servo_env.model.sensors import SensorModel

    class Recording(SensorModel):
        def measure(self, samples, prev_phi, angle, dt_sample, rngs):
            m = samples.shape[1]
            noise = np.stack([clone_generator(g).standard_normal((m, 3)) for g in rngs])
            self.log.append((angle.copy(), noise))
            return super().measure(samples, prev_phi, angle, dt_sample, rngs)

    base = core.sensors
    rec = Recording(**{f.name: getattr(base, f.name) for f in fields(base)})
    object.__setattr__(rec, "log", [])
    core.sensors = rec
    return rec


def numba_rollout(scenarios, setting: str, policy: str, steps: int, seed: int = 0) -> dict:
    """One batched numba run: every scenario an environment, ``steps`` steps after reset."""
    from agents.baselines.controllers import ZoneTableController
    from servo_env.envs.config import EnvConfig
    from servo_env.envs.interface import info_dicts
    from servo_env.envs.tuning_core import TuningCore

    n = len(scenarios)
    core = TuningCore(n, EnvConfig(**SETTINGS[setting]))
    rec = _recording_sensors(core)
    m = core.m
    idx = np.arange(n)
    obs, _, _, _, info = core.reset(idx, [seed + b for b in idx], {"scenario": list(scenarios)})
    if rec.log:
        angle, noise0 = rec.log[-1]
    else:  # ideal sensors: no draw, and the angle is never read
        angle, noise0 = np.zeros(n), np.zeros((n, m, 3))
    out = {
        "u0": core.u.copy(),
        "angle0": angle.copy(),
        "noise0": noise0,
        "obs0": obs.copy(),
        "actions": [],
        "noise": [],
        "obs": [],
        "reward": [],
        "margin": [],
    }
    oracle = ZoneTableController(core, oracle=True) if policy == "oracle" else None
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        if oracle is not None:
            a = oracle.oracle_actions(info_dicts(info))
        else:
            a = rng.uniform(-1.0, 1.0, (n, 2)).astype(np.float32)
        rec.log.clear()
        obs, reward, _, _, info = core.step(a)
        out["actions"].append(np.asarray(a, dtype=np.float64))
        out["noise"].append(rec.log[-1][1] if rec.log else np.zeros((n, m, 3)))
        out["obs"].append(obs.copy())
        out["reward"].append(reward.copy())
        out["margin"].append(np.asarray(info["zone_margin_db"]).copy())
    for k in ("actions", "noise", "obs", "reward", "margin"):
        out[k] = np.stack(out[k], axis=1)  # (n, steps, ...)
    return out


def jax_rollout(runs: list[tuple[str, dict]], scenarios_per_run, dtype: str = "float64") -> dict:
    """The twin over the recorded runs, every episode one lane: obs, rewards, margins."""
    import jax
    import jax.numpy as jnp

    import servo_env.jax as sj

    envs = {s: sj.make(**SETTINGS[s], n_scenarios=1, dtype=dtype) for s in SETTINGS}
    env = envs["ideal"][0]
    assert all(e == env for e, _ in envs.values())  # one compiled program serves both

    def cat(key):
        return np.concatenate([r[key] for _, r in runs])

    tables, waves = [], []
    lane_params = {f: [] for f in PER_SETTING}
    for (setting, rec), scen in zip(runs, scenarios_per_run, strict=True):
        for sc in scen:
            t, w = env.scenario_arrays(sc)
            tables.append(t)
            waves.append(w)
        p = envs[setting][1]
        for f in PER_SETTING:
            lane_params[f].append(
                np.broadcast_to(getattr(p, f), (len(rec["u0"]), *np.shape(getattr(p, f))))
            )
    shared = envs["ideal"][1]
    params = shared.__class__(
        **{
            f.name: (
                jnp.asarray(np.concatenate(lane_params[f.name]))
                if f.name in PER_SETTING
                else getattr(shared, f.name)
            )
            for f in fields(shared)
        }
    )
    axes = shared.__class__(
        **{f.name: (0 if f.name in PER_SETTING else None) for f in fields(shared)}
    )

    @jax.jit
    def run(tables, waves, u0, angle0, noise0, actions, noise, params):
        start = jax.vmap(env.start, in_axes=(0, 0, 0, 0, 0, axes))
        step = jax.vmap(env.step_with_noise, in_axes=(0, 0, 0, axes))
        obs0, state = start(tables, waves, u0, angle0, noise0, params)

        def body(state, xs):
            a, z = xs
            obs, state, reward, _, info = step(state, a, z, params)
            return state, (obs, reward, info["zone_margin_db"], info["integration_failed"])

        _, ys = jax.lax.scan(body, state, (jnp.swapaxes(actions, 0, 1), jnp.swapaxes(noise, 0, 1)))
        return obs0, *(jnp.swapaxes(v, 0, 1) for v in ys)

    args = [np.stack(tables), np.stack(waves)] + [
        cat(k) for k in ("u0", "angle0", "noise0", "actions", "noise")
    ]
    t0 = time.perf_counter()
    compiled = run.lower(*args, params).compile()
    t1 = time.perf_counter()
    res = jax.block_until_ready(compiled(*args, params))
    t2 = time.perf_counter()
    obs0, obs, reward, margin, failed = (np.asarray(v) for v in res)
    return {
        "obs0": obs0,
        "obs": obs,
        "reward": reward,
        "margin": margin,
        "failed": failed,
        "compile_s": t1 - t0,
        "run_s": t2 - t1,
    }


def agreement(scenarios, steps: int, combos, dtype: str = "float64") -> dict:
    """Largest differences of the twin from the numba env over ``combos`` of (setting, policy)."""
    runs = [(s, numba_rollout(scenarios, s, pol, steps)) for s, pol in combos]
    twin = jax_rollout(runs, [scenarios] * len(runs), dtype)

    def cat(key):
        return np.concatenate([r[key] for _, r in runs])

    obs_err = np.abs(twin["obs"] - cat("obs")).max(axis=2)  # (episodes, steps)
    per_combo, lane = {}, 0
    for (setting, pol), (_, rec) in zip(combos, runs, strict=True):
        lanes = slice(lane, lane + len(rec["u0"]))
        lane = lanes.stop
        per_combo[f"{setting}/{pol}"] = {
            "episodes": len(rec["u0"]),
            "obs": float(obs_err[lanes].max()),
            "steps_beyond_1e-6": int(np.sum(obs_err[lanes] > 1e-6)),
            "reward": float(np.max(np.abs(twin["reward"][lanes] - rec["reward"]))),
            "margin": float(np.max(np.abs(twin["margin"][lanes] - rec["margin"]))),
        }
    beyond = obs_err > 1e-6
    return {
        "obs": float(
            max(
                np.max(np.abs(twin["obs0"] - cat("obs0"))),
                np.max(np.abs(twin["obs"] - cat("obs"))),
            )
        ),
        "reward": float(np.max(np.abs(twin["reward"] - cat("reward")))),
        "episode_reward": float(
            np.max(np.abs(twin["reward"].sum(axis=1) - cat("reward").sum(axis=1)))
        ),
        "obs_within_1e-6": float(np.mean(obs_err <= 1e-6)),
        # the steps beyond 1e-6, and the step after each: a difference that stays beyond
        # 1e-6 the next step is more than one interval's
        "steps_beyond_1e-6": int(beyond.sum()),
        "beyond_1e-6_next_step_too": int(np.sum(beyond[:, :-1] & beyond[:, 1:])),
        "obs_after_beyond_1e-6": float(obs_err[:, 1:][beyond[:, :-1]].max(initial=0.0)),
        "steps": int(obs_err.size),
        "combos": per_combo,
        "margin": float(np.max(np.abs(twin["margin"] - cat("margin")))),
        "failed": int(twin["failed"].sum()),
        "episodes": len(cat("u0")),
        "compile_s": twin["compile_s"],
        "run_s": twin["run_s"],
    }


COMBOS = [(s, p) for s in SETTINGS for p in ("oracle", "random")]


def main() -> None:
    """The full check by hand: print the largest differences over the test scenarios."""
    import jax

    from agents.common.scenario_sets import load

    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=48, help="first N test scenarios (1-48)")
    ap.add_argument("--steps", type=int, default=200, help="steps per episode (1-200)")
    ap.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    ap.add_argument("--json", type=Path, help="also write the figures to this .json file")
    args = ap.parse_args()
    if not 1 <= args.scenarios <= 48 or not 1 <= args.steps <= 200:
        ap.error("--scenarios must be in [1, 48] and --steps in [1, 200]")
    if args.json is not None and args.json.suffix != ".json":
        ap.error(f"--json must name a .json file, got {str(args.json)!r}")
    scen, _ = load("test")
    t0 = time.perf_counter()
    fig = agreement(scen[: args.scenarios], args.steps, COMBOS, args.dtype)
    fig["total_s"] = time.perf_counter() - t0
    for k, v in fig.items():
        print(f"{k:16s} {v:.3g}" if isinstance(v, float) else f"{k:16s} {v}")
    if args.json is not None:
        config = {"scenarios": args.scenarios, "steps": args.steps, "dtype": args.dtype}
        config |= {"combos": [list(c) for c in COMBOS], "realistic": REALISTIC}
        path = _write_result(args.json, {"config": config, **fig})
        print(f"wrote {path}")


def _write_result(path: Path, payload: dict) -> Path:
    """``bench/_report.py``'s ``write_result`` (bench/ is scripts, not a package)."""
    src = Path(__file__).resolve().parent.parent / "bench" / "_report.py"
    spec = importlib.util.spec_from_file_location("bench_report", src)
    report = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_report", report)
    spec.loader.exec_module(report)
    return report.write_result(path.stem, payload, path.parent)


if __name__ == "__main__":
    main()
