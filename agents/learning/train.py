"""Train an RL tuning policy on servo_env/ServoTuning-v1 (``servo-train``, ``python train.py``).

    servo-train --algo ppo --seed 1 --out runs/ppo_s1
    servo-train --resume runs/ppo_s1            # newest complete model of the run
    servo-train --resume runs/ppo/s1/best/best_model.zip --out runs/from_best
    servo-train --conf-file C.yml --init-policy agents/data/student_residual/s1/model.zip

``--init-policy`` starts a new run (its own hyperparameters) from another run's policy:
RL fine-tuning of a trained policy, such as a DAgger student.

Hyperparameters come from ``agents/hyperparams/ALGO.yml`` (rl-zoo3's format, keyed by env
id) or ``--conf-file``; ``-params KEY:VALUE`` overrides entries as rl-zoo3's ``-params``
does, ``--n-envs``/``--timesteps`` override ``n_envs``/``n_timesteps`` and ``--env-kwargs``
the env options.  The run folder (``agents/runs/model_set.py``) is self-contained: a resume reads
its hyperparameters and env options from it, and the statistics of the exact model
resumed.  ``--timesteps`` is the run's total, counted from its start: a resume trains
``TIMESTEPS`` minus the steps the model already has.

Every argument is checked before anything is written (argparse message, exit code 2).
SIGINT/SIGTERM end the run at the next env step: the model and its statistics are saved
as ``model.zip`` (atomic, as every checkpoint), and the exit code is ``128 + signal``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from agents.common.arguments import (
    MAX_N_ENVS,
    StoreDict,
    frequency,
    int_at_most,
    nonneg_int,
    positive_int,
    writable_dir,
)
from agents.common.paths import HYPERPARAMS
from agents.common.registry import ALGOS
from agents.learning.callbacks import StopOnSignal
from agents.runs import errors, history, hyperparams, model_set, model_zip, replay_buffer, zoo_yaml
from servo_env import ENV_ID
from servo_env.common.fileio import atomic_write_text

EVAL_SEED = 123


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="servo-train", description="Train an RL tuning policy on servo_env/ServoTuning-v1."
    )
    ap.add_argument(
        "--algo",
        default=None,
        choices=ALGOS,
        help="default ppo; on --resume, the run's (a different one is refused)",
    )
    ap.add_argument(
        "--timesteps",
        type=positive_int,
        default=None,
        help="total env steps of the run, counted from its start: a resumed model's "
        "steps count towards it (default: the YAML's n_timesteps)",
    )
    ap.add_argument(
        "--seed", type=nonneg_int, default=None, help="default 1; on --resume, the run's"
    )
    ap.add_argument(
        "--n-envs",
        type=int_at_most(MAX_N_ENVS),
        default=None,
        help=f"default: the YAML's n_envs; at most {MAX_N_ENVS}",
    )
    ap.add_argument(
        "--out",
        default=None,
        help="run folder, new or without models (default runs/ALGO_sSEED; on "
        "--resume, the resumed run's own folder)",
    )
    ap.add_argument(
        "-conf",
        "--conf-file",
        default=None,
        help="hyperparameter YAML in rl-zoo3's format (default: the package's "
        "agents/hyperparams/ALGO.yml); a run's config.yml works too",
    )
    for flags, what in (
        (("-params", "--hyperparams"), "override hyperparameters, as rl-zoo3's -params"),
        (("--env-kwargs",), "env options (envs.config.EnvConfig), as rl-zoo3's"),
    ):
        ap.add_argument(
            *flags, nargs="+", action=StoreDict, default={}, metavar="KEY:VALUE", help=what
        )
    ap.add_argument(
        "--eval-freq",
        type=frequency,
        default=None,
        help="env steps between validations on the 16 validation scenarios; -1: "
        "none (default: a tenth of the run, at most 50,000)",
    )
    ap.add_argument(
        "--checkpoint-freq",
        type=frequency,
        default=None,
        help="env steps between checkpoints; -1: none (default: a fifth of the "
        "run, at most 200,000)",
    )
    ap.add_argument(
        "--resume",
        default=None,
        metavar="MODEL_OR_RUN",
        help="continue from a model of a run (model.zip, best/best_model.zip, "
        "checkpoints/X.zip) with the statistics saved with it, or from a run "
        "folder's newest complete model",
    )
    ap.add_argument(
        "--init-policy",
        default=None,
        metavar="MODEL",
        help="start a new run's policy at MODEL's weights (features, actor, critic); "
        "its exploration noise (log_std) stays the new run's log_std_init.  MODEL must "
        "be of a ServoTuning run with the new run's frame_stack, observation shape and "
        "residual (the same base, or one that refines it, at the same scale)",
    )
    ap.add_argument(
        "--no-progress",
        action="store_true",
        help="print progress lines instead of the progress bar",
    )
    return ap


def _plan(args, ap: argparse.ArgumentParser):
    """Everything the run needs, checked; ``ap.error`` (exit 2) on the first problem."""
    checked: model_set.Checked | None = None
    if args.init_policy and args.resume:
        ap.error("--init-policy starts a new run; --resume continues one: give one of them")
    if args.resume:
        target = Path(args.resume)
        if not target.exists() and not target.with_suffix(".zip").exists():
            ap.error(f"--resume: {args.resume} does not exist")
        try:
            checked = (
                model_set.newest_complete(target)
                if target.is_dir()
                else model_set.check_set(model_set.model_set(target))
            )
        except errors.RunError as e:
            ap.error(f"--resume: {e}")
        if checked.info.layout == "zoo":
            ap.error(
                "--resume: an rl-zoo3 run resumes with rl-zoo3 (python -m rl_zoo3.train "
                "-i MODEL); servo-train resumes its own runs"
            )
        algo = checked.info.algo
        if algo not in ALGOS:
            ap.error(f"--resume: {checked.ms.run} records no algorithm in args.yml")
        if args.algo is not None and args.algo != algo:
            ap.error(f"--resume: the run was trained with {algo}, not --algo {args.algo}")
        for flag, val in (
            ("--conf-file", args.conf_file),
            ("-params", args.hyperparams),
            ("--env-kwargs", args.env_kwargs),
        ):
            if val:
                ap.error(
                    f"--resume: {flag} cannot change a resumed run; it keeps "
                    f"{checked.ms.run / 'config.yml'}"
                )
        raw = dict(checked.info.hyperparams)
        if args.n_envs is not None and args.n_envs != raw.get("n_envs"):
            ap.error(
                f"--resume: the run has n_envs {raw.get('n_envs')}; --n-envs "
                f"{args.n_envs} would not match its rollout/replay buffers"
            )
    else:
        algo = args.algo or "ppo"
        conf = Path(args.conf_file) if args.conf_file else (HYPERPARAMS / f"{algo}.yml")
        if not conf.is_file():
            ap.error(f"--conf-file: {conf} does not exist")
        try:
            raw = hyperparams.read_hyperparams(conf)
        except errors.RunError as e:
            ap.error(f"--conf-file: {e}")
        raw.update(args.hyperparams)
        if args.n_envs is not None:
            raw["n_envs"] = args.n_envs
        if args.env_kwargs:
            raw["env_kwargs"] = {**(raw.get("env_kwargs") or {}), **args.env_kwargs}
    init = None
    if args.init_policy:
        from agents.learning.rl import LearnedPolicy

        try:  # the run's one loader: its env id (ServoTuning's), algorithm and files checked
            init = LearnedPolicy.load(Path(args.init_policy), env_id=ENV_ID)
        except errors.RunError as e:
            ap.error(f"--init-policy: {e}")
    if args.timesteps is not None:
        raw["n_timesteps"] = args.timesteps
    raw.setdefault("n_envs", 8)
    if "n_timesteps" not in raw:
        ap.error("no --timesteps and no n_timesteps in the hyperparameters")
    try:
        res = hyperparams.resolve(raw)
    except errors.RunError as e:
        ap.error(f"hyperparameters: {e}")
    if init is not None:
        src = init.checked.info.resolved
        if not hyperparams.same_correction(src.residual, res.residual):
            ap.error(
                f"--init-policy: {args.init_policy} was trained with residual "
                f"{src.residual}, the new run has residual {res.residual}: its action would "
                f"mean another thing"
            )
        if src.frame_stack != res.frame_stack:
            ap.error(
                f"--init-policy: {args.init_policy} was trained with frame_stack "
                f"{src.frame_stack}, the new run has frame_stack {res.frame_stack}: its "
                f"policy would read other observations"
            )
    done = checked.timesteps if checked else 0
    if checked is not None and done >= res.n_timesteps:  # n_timesteps >= 1 (resolve)
        ap.error(
            f"--resume: {checked.ms.model} already has {done} steps, the run's total "
            f"is {res.n_timesteps}: raise --timesteps to continue it"
        )
    if args.seed is None:
        args.seed = int((checked.info.args.get("seed") if checked else None) or 1)
    if checked is not None and args.out is None:  # checked: --resume's run
        out = checked.ms.run
    else:
        out = Path(args.out or f"runs/{algo}_s{args.seed}")
        same = checked is not None and out.resolve() == checked.ms.run.resolve()
        if not same and out.is_dir() and any(out.rglob("*.zip")):
            ap.error(
                f"--out: {out} already holds a run's models (runs are not mixed: "
                f"continue it with --resume {out}, or choose another --out)"
            )
    # --resume RUN chose the newest complete model itself (newer broken ones are debris)
    if checked and not Path(args.resume).is_dir() and out.resolve() == checked.ms.run.resolve():
        newest = max(
            (model_set.zip_timesteps(m.model) for m in model_set.candidates(out) if _readable(m)),
            default=0,
        )
        if done < newest:
            ap.error(
                f"--resume: {checked.ms.model} ({done} steps) is older than the run's "
                f"newest model ({newest} steps); continuing it in place would mix two "
                f"histories in one folder: give a new --out"
            )
    why = writable_dir(out)
    if why:
        ap.error(f"--out: {why}")
    return algo, raw, res, checked, init, out


def _readable(ms) -> bool:
    try:
        model_set.zip_timesteps(ms.model)
    except errors.RunError:
        return False
    return True


def _eval_freq(args, total):
    f = args.eval_freq if args.eval_freq is not None else min(50_000, max(total // 10, 1))
    return f


def _checkpoint_freq(args, total):
    return (
        args.checkpoint_freq
        if args.checkpoint_freq is not None
        else min(200_000, max(total // 5, 1))
    )


def main(argv=None) -> int:
    return StopOnSignal.around(_main, argv)


def _main(argv, stop: StopOnSignal) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    algo, raw, res, checked, init, out = _plan(args, ap)

    import torch
    from stable_baselines3.common.utils import set_random_seed

    from agents.common import scenario_sets
    from agents.common.metrics import DOMAIN_METRICS
    from agents.learning.callbacks import (
        AtomicCheckpointCallback,
        DomainMetricsCallback,
        ProgressPrinter,
        ServoEvalCallback,
    )
    from agents.learning.rl import algo_class, make_vec_env
    from agents.learning.start import load_policy_weights, zero_mean_action

    torch.set_num_threads(1)  # the plant core and torch share two cores (README, "Training")
    done = checked.timesteps if checked else 0
    total = res.n_timesteps
    # a resumed run draws new scenarios, not the first ones again
    seed = (args.seed + done) % 2**32
    set_random_seed(seed)
    # Build everything in memory first: a bad hyperparameter or env option is refused
    # before the run folder is touched.
    try:
        venv = make_vec_env(
            res.n_envs,
            seed,
            frame_stack=res.frame_stack,
            normalize=res.normalize,
            env_kwargs=res.env_kwargs,
            vecnormalize=checked.vecnormalize if checked else None,
            residual=res.residual,
        )
        val, _ = scenario_sets.load("val")
        eval_env = make_vec_env(
            len(val),
            EVAL_SEED,
            frame_stack=res.frame_stack,
            normalize=res.normalize,
            env_kwargs={**res.env_kwargs, "scenarios": val},
            training=False,
            fixed_scenarios=True,
            residual=res.residual,
        )
        cls = algo_class(algo)
        if checked:
            model = model_zip.load_model(
                checked,
                cls,
                observation_space=None,
                action_space=None,
                env=venv,
                tensorboard_log=str(out / "tb"),
            )
            if checked.replay_buffer is not None:
                # what load_replay_buffer does, from the arrays check_set read
                replay_buffer.restore(
                    model.replay_buffer, checked.replay_buffer, str(checked.ms.replay_buffer)
                )
        else:
            model = cls(
                res.policy,
                venv,
                seed=seed,
                device="cpu",
                verbose=0,
                tensorboard_log=str(out / "tb"),
                **res.model_kwargs,
            )
            if init is not None:
                try:  # the observation shapes, then every parameter's name and shape
                    load_policy_weights(model, init)
                except ValueError as e:
                    ap.error(f"--init-policy: {e}")
            elif res.residual is not None:
                zero_mean_action(model)
    except Exception as e:  # any failure here is a bad hyperparameter or env option
        ap.error(f"cannot build the {algo} run: {type(e).__name__}: {e}")
    off_policy = algo in model_set.OFF_POLICY
    if stop.signum is not None:  # stopped (as stop.stopped, but narrowed for mypy)
        print(f"interrupted by signal {stop.signum} before training; nothing written")
        return 128 + stop.signum

    carried = None
    if checked:
        try:
            carried = history.carry(checked, out, DOMAIN_METRICS)
        except errors.RunError as e:
            ap.error(f"--resume: {e}")
    out.mkdir(parents=True, exist_ok=True)
    if carried is not None and out.resolve() != checked.ms.run.resolve():
        if carried.best is not None:
            model_set.copy_set(carried.best, model_set.model_set(out / "best" / "best_model.zip"))
        if carried.history["timesteps"]:
            history.write_history(out, carried.history)
    if not (checked and out.resolve() == checked.ms.run.resolve()):
        atomic_write_text(
            out / "args.yml", zoo_yaml.dump_yaml({**vars(args), "algo": algo, "out": str(out)})
        )
    atomic_write_text(out / "config.yml", zoo_yaml.dump_yaml({ENV_ID: raw}))

    n = res.n_envs
    callbacks = [stop, DomainMetricsCallback()]
    ckpt_freq, eval_freq = _checkpoint_freq(args, total), _eval_freq(args, total)
    if ckpt_freq > 0:
        callbacks.append(
            AtomicCheckpointCallback(
                max(ckpt_freq // n, 1),
                str(out / "checkpoints"),
                name_prefix=algo,
                save_replay_buffer=off_policy,
                save_vecnormalize=True,
            )
        )
    if eval_freq > 0:
        callbacks.append(
            ServoEvalCallback(
                eval_env,
                run=out,
                history=carried.history if carried else None,
                best_mean_reward=carried.bar if carried else None,
                replay_buffer=off_policy,
                n_eval_episodes=len(val),
                eval_freq=max(eval_freq // n, 1),
                deterministic=True,
                verbose=0,
            )
        )
    if args.no_progress:
        callbacks.append(ProgressPrinter(total))
    # callbacks count vector steps: the effective frequencies are multiples of n_envs
    every = {f: (str(max(f // n, 1) * n) if f > 0 else "-") for f in (eval_freq, ckpt_freq)}
    print(
        f"{'resuming' if checked else 'training'} {algo} in {out}: {done} -> {total} steps, "
        f"{n} envs, validation every {every[eval_freq]} and checkpoints every "
        f"{every[ckpt_freq]} env steps" + (f", from {checked.ms.model}" if checked else "")
    )
    t0 = time.perf_counter()
    warm: dict = {"steps": 0, "explained_variance": []}  # as warm_up_critic returns
    if res.critic_warmup and not checked:
        from agents.learning.warmup import warm_up_critic

        warm = warm_up_critic(model, res.critic_warmup)
        warm["seconds"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        print(
            f"critic warm-up: {warm['steps']} env steps, explained variance "
            + ", ".join(f"{e:.3f}" for e in warm["explained_variance"])
        )
    model.learn(
        total_timesteps=total - done,
        callback=callbacks,
        progress_bar=not args.no_progress,
        reset_num_timesteps=checked is None,
        tb_log_name=algo,
    )
    seconds = time.perf_counter() - t0
    model_set.save_model_set(
        model, model_set.model_set(out / "model.zip"), replay_buffer=off_policy
    )
    steps = int(model.num_timesteps)
    atomic_write_text(
        out / "train_stats.json",
        json.dumps(
            {
                "seconds": round(seconds, 1),
                "timesteps": steps,
                "steps_per_second": round((steps - done) / max(seconds, 1e-9), 1),
                "resumed_from": str(checked.ms.model) if checked else None,
                "resumed_timesteps": done,
                "initialised_from": str(init.checked.ms.model) if init else None,
                "critic_warmup_steps": warm["steps"],
                "critic_warmup_seconds": round(warm.get("seconds", 0.0), 1),
                "critic_warmup_explained_variance": [
                    round(e, 4) for e in warm["explained_variance"]
                ],
                "interrupted_by_signal": stop.signum,
            },
            indent=1,
        ),
    )
    if stop.signum is not None:  # stopped (as stop.stopped, but narrowed for mypy)
        print(
            f"interrupted by signal {stop.signum} at {steps} steps; saved {out / 'model.zip'} "
            f"with its statistics: continue with --resume {out}"
        )
        return 128 + stop.signum
    print(f"trained {algo} to {steps} steps in {seconds:.0f} s -> {out / 'model.zip'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
