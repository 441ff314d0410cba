"""Train an RL tuning policy on ServoTuning-v0.

    python train.py --algo ppo --timesteps N --seed S --n-envs K --out runs/NAME

Hyperparameters come from ``agents/hyperparams/ALGO.yml`` (rl-zoo3 style, keyed
by env id); ``--timesteps`` and ``--n-envs`` override theirs.  The run folder
gets ``config.yml``, ``args.yml``, ``model.zip``, ``vecnormalize.pkl``,
``checkpoints/`` (every ``--checkpoint-freq`` steps, with their VecNormalize
statistics), ``best/`` (EvalCallback on the validation scenarios,
``agents/data/scenarios_val.json``) and ``tb/`` (TensorBoard:
``tensorboard --logdir runs``).  ``--resume runs/NAME/checkpoints/X.zip``
continues a run from a checkpoint.  A progress bar shows the run.

The defaults reproduce the shipped policy ``agents/data/ppo_default`` (12 min here):
``python train.py --algo ppo --seed 1 --out runs/ppo_default``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import yaml

from agents import scenario_sets
from agents.rl import ALGOS, algo_class, load_hyperparams, make_vec_env

EVAL_SEED = 123


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1].strip())
    ap.add_argument("--algo", default="ppo", choices=ALGOS)
    ap.add_argument("--timesteps", type=float, default=None,
                    help="total env steps (default: the YAML's n_timesteps)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--n-envs", type=int, default=None, help="default: the YAML's n_envs")
    ap.add_argument("--out", default=None, help="run folder (default runs/ALGO_sSEED)")
    ap.add_argument("--hyperparams", default=None, help="YAML file (default agents/hyperparams)")
    ap.add_argument("--eval-freq", type=int, default=50_000, help="env steps between evaluations")
    ap.add_argument("--checkpoint-freq", type=int, default=200_000)
    ap.add_argument("--resume", default=None, help="checkpoint .zip to continue from")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.seed < 0:
        raise SystemExit("--seed must be >= 0")
    import torch
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.utils import set_random_seed

    hp = load_hyperparams(args.algo, args.hyperparams)
    n_envs = int(args.n_envs or hp.pop("n_envs", 8))
    hp.pop("n_envs", None)
    total = int(args.timesteps or hp.pop("n_timesteps"))
    hp.pop("n_timesteps", None)
    if n_envs < 1 or total < 1:
        raise SystemExit("--n-envs and --timesteps must be >= 1")
    frame_stack = int(hp.pop("frame_stack", 1))
    normalize = hp.pop("normalize", None)
    normalize = eval(normalize) if isinstance(normalize, str) else normalize  # noqa: S307
    env_kwargs = hp.pop("env_kwargs", {}) or {}
    policy = hp.pop("policy")
    for key in ("learning_rate", "clip_range"):
        if isinstance(hp.get(key), str) and hp[key].startswith("lin_"):
            hp[key] = linear_schedule(float(hp[key][4:]))
    if isinstance(hp.get("policy_kwargs"), str):
        from agents import features

        # rl-zoo3 convention: a Python expression; our extractors are in scope.
        scope = {"dict": dict, "SignalStats": features.SignalStats}
        hp["policy_kwargs"] = eval(hp["policy_kwargs"], scope)  # noqa: S307
    out = Path(args.out or f"runs/{args.algo}_s{args.seed}")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # the plant core and torch share two cores
    set_random_seed(args.seed)

    venv = make_vec_env(n_envs, args.seed, frame_stack=frame_stack, normalize=normalize,
                        env_kwargs=env_kwargs,
                        vecnormalize=_vn_beside(args.resume) if args.resume else None)
    val, _ = scenario_sets.load("val")
    eval_env = make_vec_env(len(val), EVAL_SEED, frame_stack=frame_stack, normalize=normalize,
                            env_kwargs={**env_kwargs, "scenarios": val}, training=False,
                            fixed_scenarios=True)

    config = {"algo": args.algo, "env_id": "ServoTuning-v0", "n_envs": n_envs,
              "n_timesteps": total, "policy": policy, "frame_stack": frame_stack,
              "normalize": normalize, "env_kwargs": env_kwargs, **hp}
    (out / "config.yml").write_text(yaml.safe_dump(json.loads(json.dumps(config, default=str))))
    (out / "args.yml").write_text(yaml.safe_dump(vars(args)))

    cls = algo_class(args.algo)
    if args.resume:
        model = cls.load(args.resume, env=venv, device="cpu", tensorboard_log=str(out / "tb"))
        reset = False
    else:
        model = cls(policy, venv, seed=args.seed, device="cpu", verbose=0,
                    tensorboard_log=str(out / "tb"), **hp)
        reset = True
    callbacks = [
        CheckpointCallback(max(args.checkpoint_freq // n_envs, 1), str(out / "checkpoints"),
                           name_prefix=args.algo, save_vecnormalize=True),
        EvalCallback(eval_env, n_eval_episodes=len(val),
                     eval_freq=max(args.eval_freq // n_envs, 1),
                     best_model_save_path=str(out / "best"), log_path=str(out / "eval"),
                     deterministic=True, verbose=0),
    ]
    t0 = time.perf_counter()
    model.learn(total_timesteps=total, callback=callbacks, progress_bar=not args.no_progress,
                reset_num_timesteps=reset, tb_log_name=args.algo)
    seconds = time.perf_counter() - t0
    model.save(out / "model.zip")
    if hasattr(venv, "save"):  # VecNormalize is outermost (agents.rl.make_vec_env)
        venv.save(str(out / "vecnormalize.pkl"))
    (out / "train_stats.json").write_text(json.dumps(
        {"seconds": round(seconds, 1), "timesteps": int(model.num_timesteps),
         "steps_per_second": round(total / seconds, 1)}, indent=1))
    print(f"trained {args.algo} for {total} steps in {seconds:.0f} s -> {out / 'model.zip'}")
    return 0


def linear_schedule(start: float):
    """rl-zoo3's ``lin_X``: ``X`` times the remaining progress (1 at the start, 0 at the end)."""
    def value(progress_remaining: float) -> float:
        return progress_remaining * start

    return value


def _vn_beside(checkpoint: str) -> Path | None:
    """CheckpointCallback names statistics ``PREFIX_vecnormalize_STEPS_steps.pkl``."""
    p = Path(checkpoint)
    steps = p.stem.split("_")[-2]
    cand = p.with_name(f"{p.stem.rsplit('_', 2)[0]}_vecnormalize_{steps}_steps.pkl")
    return cand if cand.exists() else None


if __name__ == "__main__":
    raise SystemExit(main())
