"""PPO on the JAX twin of ServoTuning-v1: rollout, GAE and updates in one compiled loop.

    python -m agents.learning.jax_ppo --seed 1 --out runs/jax_ppo_s1 [--timesteps N]

PureJaxRL's way: ``n_envs`` twins (``servo_env.jax``) ``vmap``-ped, each update a
``lax.scan`` of ``n_steps`` env steps, the advantages by a reversed ``lax.scan``, then
``n_epochs`` passes of minibatches through optax, and ``--eval-freq`` steps of updates
scanned in one ``jit``-ted call; between calls the host validates the policy, logs and
saves.  What SB3's ``ppo`` of ``agents/hyperparams/ppo.yml`` does, re-expressed:

* the hyperparameters are that file's (``load_hyperparams`` and ``resolve``, the ones
  ``servo-train`` reads), SB3's defaults for those it leaves out read from SB3's own
  signatures (``PPO``, ``VecNormalize``, ``RunningMeanStd``), the network
  ``agents.learning.jax_network.ActorCritic``;
* the frame stack is ``VecFrameStack``'s (a new episode's stack zeros but its first
  frame), the observation normalisation ``VecNormalize``'s (running mean and variance of
  the stacked observation, updated by every step's batch, ``clip((x - mean) / sqrt(var +
  eps), +-clip_obs)``), rewards left raw;
* the actions are sampled from the Gaussian and clipped to the box for the env, their
  unclipped log-probability kept; a truncated episode's last reward gains ``gamma
  V(final observation)`` (SB3's ``terminal_observation`` bootstrap); an integration failure
  ends its episode without it;
* GAE: ``delta_t = r_t + gamma V_{t+1} (1 - d_t) - V_t``, ``A_t = delta_t + gamma lambda
  (1 - d_t) A_{t+1}``, returns ``A + V``; per minibatch the advantages normalised
  (``ddof=1``), the clipped surrogate, the value's squared error times ``vf_coef``, minus
  ``ent_coef`` times the entropy; gradients clipped to ``max_grad_norm``; Adam
  (``eps=1e-5``, SB3's) at the learning rate's schedule of the progress remaining.

Validation is ``servo-train``'s: the deterministic policy on the 16 validation scenarios
in the numba env (``make_vec_env(..., fixed_scenarios=True)``, seed ``EVAL_SEED``), one
episode each, run in numpy by ``agents.learning.jax_policy.JaxPolicy``.  The run folder:
``policy.npz`` (the last), ``best/policy.npz``, ``evaluations.npz`` (SB3's layout),
``validation.json`` (each validation with its wall time), ``train_stats.json``,
``config.json`` and TensorBoard scalars in ``tb/``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from agents.learning.jax_config import PPOConfig

__all__ = ["PPOConfig", "main", "validate"]


def validate(policy, env_kwargs: dict) -> np.ndarray:
    """Episode returns of ``policy`` on the validation set, as ``servo-train`` validates.

    The numba env, env ``i`` on validation scenario ``i`` with seed ``EVAL_SEED + i``,
    one episode each, deterministic actions.
    """
    from agents.common import scenario_sets
    from agents.learning.rl import make_vec_env
    from agents.learning.train import EVAL_SEED

    val, _ = scenario_sets.load("val")
    venv = make_vec_env(
        len(val),
        EVAL_SEED,
        frame_stack=1,
        env_kwargs={**env_kwargs, "scenarios": val},
        training=False,
        fixed_scenarios=True,
    )
    obs = venv.reset()
    returns, live = np.zeros(len(val)), np.ones(len(val), bool)
    starts = np.ones(len(val), bool)
    while live.any():
        act, _ = policy.predict(obs, episode_start=starts, deterministic=True)
        obs, reward, starts, _ = venv.step(act)
        returns += np.where(live, reward, 0.0)
        live &= ~starts
    venv.close()
    return returns


def _scalars_writer(folder: Path):
    """TensorBoard's writer (torch's, of the ``rl`` extra), or ``None`` without it."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        print("note: no torch.utils.tensorboard; validation.json alone logs the run")
        return None
    return SummaryWriter(str(folder))


def build_parser() -> argparse.ArgumentParser:
    """The CLI's parser (module docstring)."""
    from agents.common.arguments import int_at_most, nonneg_int

    ap = argparse.ArgumentParser(
        prog="python -m agents.learning.jax_ppo",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--seed", type=nonneg_int, default=0)
    ap.add_argument("--out", required=True, help="the run folder")
    ap.add_argument("--conf", default=None, help="hyperparameters (default: ppo.yml's)")
    ap.add_argument("--timesteps", type=int_at_most(10**10), default=None)
    ap.add_argument("--n-envs", type=int_at_most(1 << 16), default=None)
    ap.add_argument(
        "--eval-freq",
        type=int_at_most(10**10),
        default=50_000,
        help="env steps between validations, rounded to whole updates (default 50000)",
    )
    ap.add_argument("--env-dtype", choices=("float64", "float32"), default="float64")
    ap.add_argument("--no-progress", action="store_true", help="print lines, no progress bar")
    return ap


def main(argv=None) -> int:
    """Train one policy (module docstring); 0, or 2 on a bad argument."""
    ap = build_parser()
    args = ap.parse_args(argv)
    from agents.common.arguments import writable_dir

    out = Path(args.out)
    if why := writable_dir(out):
        ap.error(f"--out: {why}")
    over = {k: v for k, v in (("n_timesteps", args.timesteps), ("n_envs", args.n_envs)) if v}
    try:
        cfg = PPOConfig.from_hyperparams(args.conf, **over)
    except Exception as e:  # RunError, ValueError: a key this trainer cannot run
        ap.error(f"hyperparameters: {e}")
    chunk = max(1, round(args.eval_freq / cfg.rollout))
    if cfg.rollout % cfg.batch_size:
        ap.error(f"batch_size {cfg.batch_size} must divide n_envs x n_steps = {cfg.rollout}")

    import jax

    jax.config.update("jax_enable_x64", args.env_dtype == "float64")
    import servo_env.jax as sj
    from agents.learning.jax_loop import Trainer
    from agents.learning.jax_policy import JaxPolicy, save_policy
    from agents.runs.history import write_history
    from servo_env.common.fileio import atomic_write_text

    try:
        env, env_params = sj.make(dtype=args.env_dtype, **cfg.env_kwargs)
    except (TypeError, ValueError) as e:
        ap.error(f"env_kwargs: {e}")
    trainer = Trainer(cfg, env, env_params, chunk)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "config.json", json.dumps(asdict(cfg), indent=1) + "\n")
    t0 = time.perf_counter()
    runner = trainer.init(jax.random.key(args.seed))
    compiled = trainer.run_chunk.lower(runner).compile()
    compile_s = time.perf_counter() - t0
    print(
        f"jax_ppo: {cfg.n_envs} envs x {cfg.n_steps} steps, {cfg.n_updates} updates, "
        f"validation every {chunk * cfg.rollout} steps; compiled in {compile_s:.1f} s"
    )
    from tqdm.auto import tqdm

    writer = _scalars_writer(out / "tb")
    total = cfg.n_updates * cfg.rollout
    hist: dict[str, list] = {"timesteps": [], "results": [], "ep_lengths": []}
    rows: list[dict] = []
    best = -math.inf
    bar = tqdm(total=total, unit="step", disable=args.no_progress)
    done = 0
    while done < cfg.n_updates:
        runner, m = compiled(runner)
        m = jax.device_get(m)
        n_real = min(chunk, cfg.n_updates - done)
        done += n_real
        steps = done * cfg.rollout
        arrays = trainer.policy_arrays(runner)
        meta = trainer.meta(args.seed, steps)
        save_policy(out / "policy.npz", arrays, meta)
        policy = JaxPolicy.load(out / "policy.npz")
        returns = validate(policy, cfg.env_kwargs)
        seconds = time.perf_counter() - t0
        ep_n = int(np.sum(m["ep_n"][:n_real]))
        row = {
            "timesteps": steps,
            "seconds": round(seconds, 2),
            "validation_return": float(returns.mean()),
            "train_episode_return": float(np.sum(m["ep_sum"][:n_real]) / max(ep_n, 1)),
            "integration_failures": int(np.sum(m["failed"][:n_real])),
            **{k: float(m[k][n_real - 1]) for k in ("pg_loss", "value_loss", "approx_kl")},
            "clip_fraction": float(m["clip_fraction"][n_real - 1]),
            "learning_rate": float(m["learning_rate"][n_real - 1]),
            "load_1min": os.getloadavg()[0],  # the machine's, for the wall times' context
        }
        if not all(math.isfinite(v) for v in row.values()):
            raise FloatingPointError(f"a non-finite training figure at {steps} steps: {row}")
        rows.append(row)
        hist["timesteps"].append(steps)
        hist["results"].append(returns)
        hist["ep_lengths"].append(np.full(len(returns), env.horizon))
        if row["validation_return"] > best:
            best = row["validation_return"]
            save_policy(out / "best" / "policy.npz", arrays, meta)
        write_history(out, hist)
        atomic_write_text(out / "validation.json", json.dumps(rows, indent=1) + "\n")
        if writer is not None:
            for k, v in row.items():
                if k not in ("timesteps", "seconds"):
                    writer.add_scalar(f"jax_ppo/{k}", v, steps)
            writer.flush()
        bar.update(n_real * cfg.rollout)
        bar.set_postfix(val=f"{row['validation_return']:.2f}")
        if args.no_progress:
            print(
                f"{steps:>9} steps {seconds:7.1f} s: validation {row['validation_return']:6.2f}, "
                f"training episodes {row['train_episode_return']:6.2f}"
            )
    bar.close()
    seconds = time.perf_counter() - t0
    stats = {
        "seconds": round(seconds, 1),
        "compile_seconds": round(compile_s, 1),
        "timesteps": total,
        "steps_per_second": round(total / (seconds - compile_s), 1),
        "best_validation_return": best,
        "n_envs": cfg.n_envs,
        "env_dtype": args.env_dtype,
    }
    atomic_write_text(out / "train_stats.json", json.dumps(stats, indent=1) + "\n")
    print(f"jax_ppo: {total} steps in {seconds:.1f} s; best validation return {best:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
