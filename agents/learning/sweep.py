r"""Training sweeps as Ray Tune trials: seeds x hyperparameter variants x env variants.

    python -m agents.learning.sweep --out runs/sweep1 --seeds 1,2,3 \
        --hp base: --hp lr3e4:learning_rate=3e-4 \
        --env nominal: --env floor:cavitation=true --timesteps 200000 [--ray-address ADDR]
    python -m agents.learning.sweep --out runs/sweep2 --seeds 1 --optuna 8 \
        --space learning_rate=loguniform:1e-4:1e-3 --space gamma=uniform:0.2:0.6

Each trial runs ``train.py`` as a subprocess with its documented flags
(``--algo --seed --out --timesteps --n-envs --conf-file --eval-freq
--no-progress``), so the trial's folder ``OUT/TRIAL/run`` is a normal run folder.
A variant is ``NAME:key=value,key=value`` (values read as YAML); ``--hp``
overrides the algorithm's YAML entry, ``--env`` its ``env_kwargs``; the trial's
YAML is written beside its run folder.  The trial's score is the last mean
return of the run's validation ``EvalCallback`` (``run/eval/evaluations.npz``).

``OUT/sweep.json`` indexes the trials (name, run folder relative to ``OUT``, seed,
variants, status, score, seconds), rewritten as trials finish.  Trials run
``--max-concurrent`` at a time (default 2: this machine's cores), each with one
CPU; ``train.py`` itself sets one torch thread.  Ray is optional:
``pip install 'servo-tune[cluster]'``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from agents.common.paths import HYPERPARAMS, PACKAGE_ROOT
from agents.common.registry import ALGOS
from servo_env import ENV_ID
from servo_env.common.cluster import require_ray
from servo_env.common.fileio import atomic_write_text

TRAIN = PACKAGE_ROOT / "train.py"
SWEEP_FORMAT = 1


def parse_variant(text: str) -> tuple[str, dict]:
    """``NAME:key=value,key=value`` -> ``(NAME, {key: yaml(value)})``; ``NAME:`` is empty."""
    name, sep, rest = text.partition(":")
    if not sep or not name or not name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"variant must be NAME:key=value,... (NAME alphanumeric); got {text!r}")
    out = {}
    for item in filter(None, rest.split(",")):
        key, eq, val = item.partition("=")
        if not eq or not key:
            raise ValueError(f"variant item must be key=value; got {item!r} in {text!r}")
        out[key.strip()] = _value(val)
    return name, out


def _value(text: str):
    """A YAML value, with ``3e-4`` read as a number (YAML 1.1 wants ``3.0e-4``)."""
    v = yaml.safe_load(text)
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            pass
    return v


def parse_space(text: str):
    """``key=loguniform:lo:hi`` / ``uniform:lo:hi`` / ``choice:a|b|c`` -> ``(key, tune domain)``."""
    from ray import tune

    key, _, spec = text.partition("=")
    kind, _, args = spec.partition(":")
    if kind in ("loguniform", "uniform"):
        lo, hi = (float(v) for v in args.split(":"))
        return key, getattr(tune, kind)(lo, hi)
    if kind == "choice":
        return key, tune.choice([_value(v) for v in args.split("|")])
    raise ValueError(
        f"--space must be key=loguniform:lo:hi, uniform:lo:hi or choice:a|b; got {text!r}"
    )


def trial_yaml(algo: str, hp: dict, env: dict) -> dict:
    """The algorithm's YAML document with the variant's overrides applied."""
    doc = yaml.safe_load((HYPERPARAMS / f"{algo}.yml").read_text())
    entry = dict(doc[ENV_ID])
    entry.update(hp)
    entry["env_kwargs"] = {**(entry.get("env_kwargs") or {}), **env}
    return {ENV_ID: entry}


def last_return(run: Path) -> float | None:
    """Mean return of the run's last validation evaluation (None if it never evaluated)."""
    f = run / "evaluations.npz"  # servo-train's run folder (agents/runs/folders.py)
    if not f.is_file():
        return None
    with np.load(f) as z:
        return float(np.mean(z["results"][-1])) if len(z["results"]) else None


def _trainable(config: dict) -> None:
    from ray import tune

    out = Path(config["dir"])
    run = out / "run"
    out.mkdir(parents=True, exist_ok=True)
    hp = dict(config["hp"])
    for key in config.get("space_keys", ()):  # Optuna's draws
        hp[key] = config[key]
    yml = out / "hyperparams.yml"
    yml.write_text(yaml.safe_dump(trial_yaml(config["algo"], hp, config["env"])))
    argv = [
        sys.executable,
        str(TRAIN),
        "--algo",
        config["algo"],
        "--seed",
        str(config["seed"]),
        "--out",
        str(run),
        "--timesteps",
        str(config["timesteps"]),
        "--conf-file",
        str(yml),
        "--eval-freq",
        str(config["eval_freq"]),
        "--no-progress",
    ]
    if config.get("n_envs"):
        argv += ["--n-envs", str(config["n_envs"])]
    t0 = time.perf_counter()
    with open(out / "train.log", "w") as log:
        # our own train.py with the sweep's own arguments, no shell
        rc = subprocess.call(  # noqa: S603
            argv,
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=TRAIN.parent,
        )
    score = last_return(run)
    tune.report(
        {
            "score": float("nan") if score is None else score,
            "returncode": rc,
            "seconds": round(time.perf_counter() - t0, 1),
        }
    )
    if rc != 0:
        raise RuntimeError(f"train.py exited with {rc}; see {out / 'train.log'}")


def main(argv=None) -> int:
    """Run the sweep of the module docstring; 0 if every trial is ok, else 1."""
    ap = argparse.ArgumentParser(
        prog="python -m agents.learning.sweep", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--out", required=True, help="sweep directory (trials and sweep.json)")
    ap.add_argument("--algo", default="ppo", choices=ALGOS)
    ap.add_argument("--seeds", default="1", help="comma list of seeds")
    ap.add_argument(
        "--hp",
        action="append",
        default=None,
        metavar="NAME:k=v,...",
        help="hyperparameter variant (repeatable; default base:)",
    )
    ap.add_argument(
        "--env",
        action="append",
        default=None,
        metavar="NAME:k=v,...",
        help="env variant, env_kwargs overrides (repeatable; default default:)",
    )
    ap.add_argument("--timesteps", type=int, default=None, help="default: the YAML's")
    ap.add_argument("--n-envs", type=int, default=None, help="default: the YAML's")
    ap.add_argument("--eval-freq", type=int, default=50_000)
    ap.add_argument("--max-concurrent", type=int, default=2)
    ap.add_argument(
        "--optuna",
        type=int,
        default=0,
        metavar="N",
        help="N Optuna trials over --space (per seed and env variant) instead of the --hp grid",
    )
    ap.add_argument("--space", action="append", default=[], metavar="KEY=KIND:ARGS")
    ap.add_argument("--ray-address", default=None, help="join this Ray cluster (default local)")
    args = ap.parse_args(argv)
    try:
        ray = require_ray()
        hps = [parse_variant(v) for v in (args.hp or ["base:"])]
        envs = [parse_variant(v) for v in (args.env or ["default:"])]
        seeds = [int(s) for s in args.seeds.split(",")]
    except (ImportError, ValueError) as e:
        ap.error(str(e))
    if args.optuna and not args.space:
        ap.error("--optuna needs at least one --space")
    from ray import tune

    from agents.common.arguments import writable_dir

    if why := writable_dir(Path(args.out)):
        ap.error(f"--out: {why}")
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if not ray.is_initialized():
        kw = {"address": args.ray_address} if args.ray_address else {}
        ray.init(include_dashboard=False, log_to_driver=False, **kw)
    common = {
        "algo": args.algo,
        "timesteps": args.timesteps or 0,
        "n_envs": args.n_envs,
        "eval_freq": args.eval_freq,
    }
    if args.timesteps is None:
        common["timesteps"] = int(float(trial_yaml(args.algo, {}, {})[ENV_ID]["n_timesteps"]))
    t0 = time.perf_counter()
    results = []
    if args.optuna:
        from ray.tune.search.optuna import OptunaSearch

        space = dict(parse_space(s) for s in args.space)
        for seed, (en, ev) in itertools.product(seeds, envs):
            group = f"optuna_s{seed}_{en}"

            def named(config, group=group):
                config = dict(config)
                config["dir"] = str(out / f"{group}_{tune.get_context().get_trial_id()}")
                return _trainable(config)

            tuner = tune.Tuner(
                tune.with_resources(named, {"cpu": 1}),
                param_space={
                    **common,
                    **space,
                    "seed": seed,
                    "hp": {},
                    "env": ev,
                    "space_keys": list(space),
                    "labels": ["optuna", en],
                },
                tune_config=tune.TuneConfig(
                    search_alg=OptunaSearch(),
                    metric="score",
                    mode="max",
                    num_samples=args.optuna,
                    max_concurrent_trials=args.max_concurrent,
                ),
                run_config=tune.RunConfig(storage_path=str(out / "_tune"), name=group),
            )
            results += _collect(tuner.fit(), out)
    else:
        trials = [
            {
                **common,
                "seed": s,
                "hp": hv,
                "env": ev,
                "labels": [hn, en],
                "dir": str(out / f"{hn}_{en}_s{s}"),
            }
            for (hn, hv), (en, ev), s in itertools.product(hps, envs, seeds)
        ]
        names = {len({t["dir"] for t in trials}), len(trials)}
        if len(names) != 1:
            ap.error("variant names must be unique")
        # Tune's grid search varies one key: the trial dict is unpacked by the wrapper.
        tuner = tune.Tuner(
            tune.with_resources(_unpack, {"cpu": 1}),
            param_space={"trial": tune.grid_search(trials)},
            tune_config=tune.TuneConfig(max_concurrent_trials=args.max_concurrent),
            run_config=tune.RunConfig(storage_path=str(out / "_tune"), name="grid"),
        )
        results = _collect(tuner.fit(), out)
    seconds = time.perf_counter() - t0
    index = {
        "format": SWEEP_FORMAT,
        "algo": args.algo,
        "seconds": round(seconds, 1),
        "trials": sorted(results, key=lambda r: r["name"]),
    }
    atomic_write_text(out / "sweep.json", json.dumps(index, indent=1))
    ok = sum(r["status"] == "ok" for r in results)
    print(f"{ok}/{len(results)} trials ok in {seconds:.0f} s -> {out / 'sweep.json'}")
    return 0 if ok == len(results) else 1


def _unpack(config: dict) -> None:
    return _trainable(config["trial"])


def _collect(grid, out: Path) -> list[dict]:
    rows = []
    for res in grid:
        cfg = res.config.get("trial", res.config)
        d = Path(cfg["dir"])
        m = res.metrics or {}
        rows.append(
            {
                "name": d.name,
                "run": str((d / "run").relative_to(out)),
                "seed": cfg["seed"],
                "labels": cfg.get("labels", []),
                "hp": {**cfg["hp"], **{k: cfg[k] for k in cfg.get("space_keys", ())}},
                "env": cfg["env"],
                "status": "ok" if res.error is None and m.get("returncode") == 0 else "failed",
                "score": m.get("score"),
                "seconds": m.get("seconds"),
            }
        )
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
