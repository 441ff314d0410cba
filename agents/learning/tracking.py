"""``python -m agents.learning.tracking``: train a PPO tuner of servo_env/ServoTracking-v0.

    python -m agents.learning.tracking --seed 1 --out runs/tracking_s1

Hyperparameters: the ``servo_env/ServoTracking-v0`` entry of ``agents/hyperparams/ppo.yml``
(rl-zoo3's format; ``--conf-file`` for another file), with ``--timesteps`` and
``--n-envs`` overriding ``n_timesteps`` and ``n_envs``.  The training stack is
``agents.learning.rl.make_vec_env(env_id=TRACKING_ID)``: the native SB3 VecEnv over the
one core, SB3's ``VecMonitor``, ``VecFrameStack`` and ``VecNormalize``.  Training
episodes are drawn from env seeds ``seed + i`` onwards.

Model selection: every ``--eval-freq`` env steps the deterministic policy runs the
``--eval-episodes`` validation episodes (env seeds ``VAL_SEED0 + i``, the same each
time; disjoint from the benchmark's test episodes), through SB3's ``EvalCallback``;
a new best mean return is saved as ``best/best_model.zip`` with its ``VecNormalize``
statistics.  TensorBoard logs go to ``OUT/tb`` (``eval/mean_reward`` is the
validation return); SB3's progress bar shows the run.

The run folder has the layout of ``agents/runs/model_set.py`` (``args.yml``,
``config.yml`` keyed by ``servo_env/ServoTracking-v0``, ``model.zip`` with
``vecnormalize.npz``, ``best/``, SB3's ``evaluations.npz``, ``train_stats.json``), so
``agents.learning.rl.LearnedPolicy.load(path, env_id=TRACKING_ID)`` evaluates it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from agents.common.arguments import MAX_N_ENVS, int_at_most, nonneg_int, positive_int
from agents.common.tracking_episodes import HORIZON, VAL_SEED0
from agents.learning.callbacks import SaveBestCallback, StopOnSignal
from agents.runs import errors, hyperparams, model_set, zoo_yaml
from servo_env import TRACKING_ID
from servo_env.common.fileio import atomic_write_text


def build_parser() -> argparse.ArgumentParser:
    """The command line of the module docstring."""
    ap = argparse.ArgumentParser(
        prog="python -m agents.learning.tracking",
        description="Train a PPO tuner of servo_env/ServoTracking-v0.",
    )
    ap.add_argument("--seed", type=nonneg_int, default=1, help="default 1")
    ap.add_argument("--out", required=True, help="run folder (new, or without a model)")
    ap.add_argument("--conf-file", default=None, help="hyperparameter YAML (default ppo.yml)")
    ap.add_argument("--timesteps", type=positive_int, default=None, help="default: the YAML's")
    ap.add_argument("--n-envs", type=int_at_most(MAX_N_ENVS), default=None)
    ap.add_argument(
        "--eval-freq", type=nonneg_int, default=50_000, help="env steps; 0: no validation"
    )
    ap.add_argument("--eval-episodes", type=int_at_most(256), default=16)
    ap.add_argument(
        "--init-policy",
        default=None,
        metavar="MODEL",
        help="start the policy at MODEL's weights and its normalisation statistics "
        "(fine-tuning, for example across a plant spread); MODEL must be of a "
        "ServoTracking run with this run's frame_stack and observation shape",
    )
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def main(argv=None) -> int:
    """Train, save the run folder; 0 (``128 + signal`` if stopped by SIGINT/SIGTERM)."""
    return StopOnSignal.around(_main, argv)


def _main(argv, stop: StopOnSignal) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.eval_episodes < 1:
        ap.error(f"--eval-episodes must be in [1, 256]; got {args.eval_episodes}")
    out = Path(args.out)
    if model_set.model_set(out / "model.zip").exists:
        ap.error(f"--out {out} already holds a model; choose a new folder")
    from agents.common.arguments import writable_dir

    if why := writable_dir(out):
        ap.error(f"--out: {why}")
    try:
        path = Path(args.conf_file) if args.conf_file else None
        from agents.learning.rl import load_hyperparams

        raw = load_hyperparams("ppo", path, env_id=TRACKING_ID)
        if args.timesteps is not None:
            raw["n_timesteps"] = args.timesteps
        if args.n_envs is not None:
            raw["n_envs"] = args.n_envs
        res = hyperparams.resolve(raw)
    except errors.RunError as e:
        ap.error(str(e))
    init = None
    if args.init_policy:
        from agents.learning.rl import LearnedPolicy

        try:  # the run's one loader: its env id, algorithm and files checked
            init = LearnedPolicy.load(Path(args.init_policy), env_id=TRACKING_ID)
        except errors.RunError as e:
            ap.error(f"--init-policy: {e}")
        src = init.checked.info.resolved
        if src.frame_stack != res.frame_stack or (src.normalize is None) != (res.normalize is None):
            ap.error(
                f"--init-policy: {args.init_policy} was trained with frame_stack "
                f"{src.frame_stack} and normalize {src.normalize}, the new run has "
                f"{res.frame_stack} and {res.normalize}: its policy would read other "
                "observations"
            )

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.utils import set_random_seed

    from agents.learning.rl import make_vec_env

    torch.set_num_threads(1)  # the plant core and torch share two cores
    set_random_seed(args.seed)
    try:
        venv = make_vec_env(
            res.n_envs,
            args.seed,
            env_kwargs=res.env_kwargs,
            frame_stack=res.frame_stack,
            normalize=res.normalize,
            # a fine-tuning carries on the statistics its policy was trained with
            vecnormalize=None if init is None else init.checked.vecnormalize,
            env_id=TRACKING_ID,
        )
        eval_env = make_vec_env(
            args.eval_episodes,
            VAL_SEED0,
            env_kwargs=res.env_kwargs,
            training=False,
            reseed=True,
            frame_stack=res.frame_stack,
            normalize=res.normalize,
            env_id=TRACKING_ID,
        )
        model = PPO(
            res.policy,
            venv,
            seed=args.seed,
            device="cpu",
            verbose=0,
            tensorboard_log=str(out / "tb"),
            **res.model_kwargs,
        )
        if init is not None:
            from agents.learning.start import load_policy_weights

            try:  # the observation shapes, then every parameter's name and shape
                load_policy_weights(model, init)
            except ValueError as e:
                ap.error(f"--init-policy: {e}")
    except Exception as e:  # any failure here is a bad hyperparameter or env option
        ap.error(f"cannot build the run: {type(e).__name__}: {e}")
    if stop.signum is not None:  # stopped (as stop.stopped, but narrowed for mypy)
        print(f"interrupted by signal {stop.signum} before training; nothing written")
        return 128 + stop.signum
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(
        out / "args.yml", zoo_yaml.dump_yaml({**vars(args), "algo": "ppo", "out": str(out)})
    )
    atomic_write_text(out / "config.yml", zoo_yaml.dump_yaml({TRACKING_ID: res.raw}))
    callbacks: list = [stop]
    if args.eval_freq > 0:
        callbacks.append(
            EvalCallback(
                eval_env,
                callback_on_new_best=SaveBestCallback(out / "best", replay_buffer=False),
                log_path=str(out),  # evaluations.npz: every validation's episode returns
                n_eval_episodes=args.eval_episodes,
                eval_freq=max(args.eval_freq // res.n_envs, 1),
                deterministic=True,
                verbose=0,
            )
        )
    total = res.n_timesteps
    print(
        f"training ppo on {TRACKING_ID} in {out}: {total} steps, {res.n_envs} envs, "
        f"validation on {args.eval_episodes} episodes of {HORIZON} steps every "
        f"{args.eval_freq} steps"
    )
    t0 = time.perf_counter()
    model.learn(
        total_timesteps=total,
        callback=callbacks,
        progress_bar=not args.no_progress,
        tb_log_name="ppo",
    )
    seconds = time.perf_counter() - t0
    model_set.save_model_set(model, model_set.model_set(out / "model.zip"), replay_buffer=False)
    steps = int(model.num_timesteps)
    best = callbacks[-1].best_mean_reward if args.eval_freq > 0 else None
    atomic_write_text(
        out / "train_stats.json",
        json.dumps(
            {
                "seconds": round(seconds, 1),
                "timesteps": steps,
                "steps_per_second": round(steps / max(seconds, 1e-9), 1),
                "best_validation_return": None if best is None else round(float(best), 2),
                "initialised_from": str(init.checked.ms.model) if init else None,
                "interrupted_by_signal": stop.signum,
            },
            indent=1,
        ),
    )
    if stop.signum is not None:  # stopped (as stop.stopped, but narrowed for mypy)
        print(f"interrupted by signal {stop.signum} at {steps} steps; saved {out / 'model.zip'}")
        return 128 + stop.signum
    print(f"trained ppo to {steps} steps in {seconds:.0f} s -> {out / 'model.zip'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
