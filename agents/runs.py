"""Run folders: what a training run leaves behind, and how every tool reads it back.

A run folder written by ``servo-train`` (``agents/train.py``)::

    RUN/config.yml         {ENV_ID: hyperparameters}, exactly as given (schedules such as
                           ``lin_5e-4`` and ``policy_kwargs`` stay the strings they were),
                           with the CLI's overrides and ``env_kwargs`` (the env options)
                           folded in: loadable by ``servo-train --conf-file`` and by
                           ``python -m rl_zoo3.train -conf``
    RUN/args.yml           the command line (algo, seed, frequencies, ...)
    RUN/model.zip          the final model (or the one saved on SIGINT/SIGTERM)
    RUN/vecnormalize.pkl   its VecNormalize statistics
    RUN/replay_buffer.pkl  its replay buffer (off-policy algorithms)
    RUN/best/              best_model.zip + the same companions, at the best validation
    RUN/checkpoints/       ALGO_N_steps.zip + ALGO_vecnormalize_N_steps.pkl
                           (+ ALGO_replay_buffer_N_steps.pkl): SB3's CheckpointCallback names
    RUN/evaluations.npz    validation returns (EvalCallback's keys)
    RUN/train_stats.json   wall time, steps, steps/s, whether interrupted
    RUN/tb/                TensorBoard

Every model is saved by :func:`save_model_set`: companions first, the model's zip last,
each through ``servo_env.fileio.atomic_write``.  A model's zip therefore exists only once
its companions are complete, and nothing is ever half-written: a kill at any moment leaves
the previous set intact (the newest *complete* set is what :func:`newest_complete` finds).

:func:`model_set` maps any model of a run -- final, ``best/``, ``checkpoints/`` -- to the
statistics saved with *that* model.  It also reads rl-zoo3's layout
(``logs/ALGO/ENV_1/{ENV.zip, best_model.zip, rl_model_N_steps.zip, ENV/config.yml,
ENV/vecnormalize.pkl}``) and the first-generation folders of this project (``config.yml``
with ``algo`` at its top, stringified callables; :func:`migrate_legacy` rewrites them).
"""

from __future__ import annotations

import argparse
import json
import pickle
import re
import zipfile
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from servo_env import ENV_ID
from servo_env.fileio import atomic_write, atomic_write_text

OFF_POLICY = ("sac",)
CHECKPOINT = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps$")


class RunError(ValueError):
    """A run folder or model that cannot be used as asked (the message says why)."""


# --- YAML ------------------------------------------------------------------------------

class _ZooLoader(yaml.SafeLoader):
    """Safe loading plus the one tag rl-zoo3 writes: its ``config.yml``/``args.yml`` are
    ``yaml.dump`` of an ``OrderedDict``.  Nothing else is constructed."""


def _ordered_dict(loader, node):
    # ``!!python/object/apply:collections.OrderedDict`` holds [[[key, value], ...]]
    seq = loader.construct_sequence(node, deep=True)
    pairs = seq[0] if seq else []
    return OrderedDict((k, v) for k, v in pairs)


_ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
                           _ordered_dict)


def read_yaml(path) -> object:
    return yaml.load(Path(path).read_text(), Loader=_ZooLoader)  # noqa: S506 (safe subclass)


def dump_yaml(data) -> str:
    return yaml.safe_dump(json.loads(json.dumps(data)), sort_keys=False)


# --- hyperparameters -------------------------------------------------------------------

def policy_kwargs_scope() -> dict:
    """The names a ``policy_kwargs`` string may use: rl-zoo3's (it ``eval``s the string in
    ``rl_zoo3.exp_manager``, where ``nn``, ``th`` and ``importlib`` are imported), so one
    YAML means the same in both tools.  Our extractors are named by import path,
    ``importlib.import_module('agents.features').SignalStats``."""
    import importlib

    import torch
    from torch import nn

    return {"dict": dict, "nn": nn, "th": torch, "importlib": importlib}


def schedule(value, key: str):
    """rl-zoo3's schedule strings, as SB3 objects: ``lin_X`` -> ``LinearSchedule(X, 0, 1)``
    (what zoo's ``SimpleLinearSchedule(X)`` computes: ``X`` times the remaining progress);
    numbers are left to SB3, which makes them constant schedules itself."""
    if not isinstance(value, str):
        return value
    kind, _, x = value.partition("_")
    if kind != "lin":
        raise RunError(f"{key}: {value!r} is not a schedule rl-zoo3 knows (lin_X)")
    try:
        start = float(x)
    except ValueError:
        raise RunError(f"{key}: {value!r}: {x!r} is not a number") from None
    from stable_baselines3.common.utils import LinearSchedule

    return LinearSchedule(start, 0.0, 1.0)


@dataclass
class Resolved:
    """Hyperparameters split as rl-zoo3 splits them: what goes to the model's constructor,
    and what builds the env stack around it."""
    raw: dict                      # as given (strings kept), for config.yml
    model_kwargs: dict             # for ALGO(policy, env, **model_kwargs)
    policy: str = "MlpPolicy"
    n_envs: int = 8
    n_timesteps: int = 0
    frame_stack: int = 1
    normalize: dict | None = None
    env_kwargs: dict = field(default_factory=dict)


MODEL_KEYS_WITH_SCHEDULES = ("learning_rate", "clip_range", "clip_range_vf")
ENV_KEYS = ("n_envs", "n_timesteps", "policy", "frame_stack", "normalize", "env_kwargs")
ZOO_ONLY = ("env_wrapper", "vec_env_wrapper", "callback", "monitor_kwargs", "noise_type",
            "noise_std")


def resolve(raw: dict) -> Resolved:
    """Turn one env's hyperparameters (a dict of an rl-zoo3 YAML) into objects, the way
    ``rl_zoo3.exp_manager`` does; raises :class:`RunError` naming the key on any problem."""
    raw = dict(raw)
    unsupported = sorted(set(raw) & set(ZOO_ONLY))
    if unsupported:
        raise RunError(f"{', '.join(unsupported)}: rl-zoo3 keys servo-train does not apply "
                       f"(train such a config with python -m rl_zoo3.train)")
    hp = {k: v for k, v in raw.items() if k not in ENV_KEYS}
    for key in MODEL_KEYS_WITH_SCHEDULES:
        if key in hp:
            hp[key] = schedule(hp[key], key)
    if isinstance(hp.get("policy_kwargs"), str):
        try:
            hp["policy_kwargs"] = eval(hp["policy_kwargs"], policy_kwargs_scope())  # noqa: S307
        except Exception as e:
            raise RunError(f"policy_kwargs {raw['policy_kwargs']!r}: {type(e).__name__}: {e}"
                           ) from None
    if "train_freq" in hp and isinstance(hp["train_freq"], list):
        hp["train_freq"] = tuple(hp["train_freq"])  # as zoo does: YAML has no tuples
    norm = raw.get("normalize")
    if isinstance(norm, str):
        try:
            norm = eval(norm, {"dict": dict})  # noqa: S307 (zoo's convention)
        except Exception as e:
            raise RunError(f"normalize {raw['normalize']!r}: {e}") from None
    if norm is True:
        norm = {}
    if norm is False:
        norm = None
    if norm is not None and not isinstance(norm, dict):
        raise RunError(f"normalize must be a bool, a dict or a dict(...) string; got {norm!r}")
    if norm is not None and "gamma" in raw:
        norm = {**norm, "gamma": raw["gamma"]}  # zoo: the normaliser discounts as the algo
    env_kwargs = raw.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise RunError(f"env_kwargs must be a mapping; got {env_kwargs!r}")
    out = Resolved(raw=raw, model_kwargs=hp, policy=str(raw.get("policy", "MlpPolicy")),
                   frame_stack=int(raw.get("frame_stack", 1) or 1), normalize=norm,
                   env_kwargs=dict(env_kwargs))
    for key in ("n_envs", "n_timesteps"):
        if key in raw:
            v = raw[key]
            if isinstance(v, bool) or not isinstance(v, int | float) or v != int(v) or v < 1:
                raise RunError(f"{key} must be a positive integer; got {v!r}")
            setattr(out, key, int(v))
    if out.frame_stack < 1:
        raise RunError(f"frame_stack must be >= 1; got {out.frame_stack}")
    return out


def read_hyperparams(path, env_id: str = ENV_ID) -> dict:
    """The entry for ``env_id`` of an rl-zoo3-style YAML (or of a run's ``config.yml``)."""
    path = Path(path)
    try:
        doc = read_yaml(path)
    except (OSError, yaml.YAMLError) as e:
        raise RunError(f"cannot read hyperparameters {path}: {e}") from None
    if not isinstance(doc, dict) or env_id not in doc or not isinstance(doc[env_id], dict):
        raise RunError(f"{path} has no entry for {env_id}")
    return dict(doc[env_id])


# --- model sets ------------------------------------------------------------------------

@dataclass
class ModelSet:
    """One saved model and the files that belong to it."""
    model: Path
    vecnormalize: Path
    replay_buffer: Path
    run: Path                      # the run folder
    kind: str                      # final / best / checkpoint
    layout: str                    # ours / zoo / legacy

    @property
    def exists(self) -> bool:
        return self.model.is_file()


@dataclass
class RunInfo:
    """What a run folder says about how its models were trained."""
    run: Path
    layout: str
    algo: str | None
    hyperparams: dict              # raw, as given
    resolved: Resolved
    args: dict

    @property
    def normalized(self) -> bool:
        return self.resolved.normalize is not None


def _zoo_params_dir(root: Path) -> Path | None:
    d = root / ENV_ID
    return d if (d / "config.yml").is_file() else None


def model_set(path) -> ModelSet:
    """The :class:`ModelSet` of a model file (``.zip`` may be left out) of any layout."""
    p = Path(path)
    if p.suffix != ".zip" and not p.exists() and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    folder = p.parent
    m = CHECKPOINT.match(p.stem)
    # rl-zoo3: models at the log folder's root, parameters in ENV_ID/
    zoo = _zoo_params_dir(folder)
    if zoo is not None and not (folder / "args.yml").is_file():
        if m:
            pre, n = m["prefix"], m["steps"]
            return ModelSet(p, folder / f"{pre}_vecnormalize_{n}_steps.pkl",
                            folder / f"{pre}_replay_buffer_{n}_steps.pkl", folder, "checkpoint",
                            "zoo")
        kind = "best" if p.stem == "best_model" else "final"
        # rl-zoo3 keeps one vecnormalize.pkl, refreshed at each new best and at the end
        return ModelSet(p, zoo / "vecnormalize.pkl", folder / "replay_buffer.pkl", folder, kind,
                        "zoo")
    own = (folder / "config.yml").is_file()  # a run may itself be named best/checkpoints
    if folder.name == "checkpoints" and m and not own:
        pre, n = m["prefix"], m["steps"]
        return ModelSet(p, folder / f"{pre}_vecnormalize_{n}_steps.pkl",
                        folder / f"{pre}_replay_buffer_{n}_steps.pkl", folder.parent,
                        "checkpoint", _layout(folder.parent))
    if folder.name == "best" and not own:
        return ModelSet(p, folder / "vecnormalize.pkl", folder / "replay_buffer.pkl",
                        folder.parent, "best", _layout(folder.parent))
    return ModelSet(p, folder / "vecnormalize.pkl", folder / "replay_buffer.pkl", folder,
                    "final", _layout(folder))


def _layout(run: Path) -> str:
    cfg = run / "config.yml"
    if not cfg.is_file():
        return "ours"
    try:
        doc = read_yaml(cfg)
    except (OSError, yaml.YAMLError):
        return "ours"
    return "legacy" if isinstance(doc, dict) and "algo" in doc and ENV_ID not in doc else "ours"


def read_run(ms: ModelSet) -> RunInfo:
    """The run's hyperparameters and arguments; :class:`RunError` if they are unreadable."""
    run = ms.run
    if ms.layout == "zoo":
        params = run / ENV_ID
        cfg = read_yaml(params / "config.yml")
        args = read_yaml(params / "args.yml") if (params / "args.yml").is_file() else {}
        raw = dict(cfg)
        if args.get("env_kwargs"):
            raw["env_kwargs"] = {**(raw.get("env_kwargs") or {}), **args["env_kwargs"]}
        return RunInfo(run, "zoo", args.get("algo"), raw, resolve(raw), dict(args))
    cfg_path = run / "config.yml"
    if not cfg_path.is_file():
        raise RunError(f"{ms.model} is not in a run folder: no config.yml in {run} (a run "
                       f"folder holds config.yml beside model.zip, best/ and checkpoints/)")
    args = read_yaml(run / "args.yml") if (run / "args.yml").is_file() else {}
    if ms.layout == "legacy":
        raw = legacy_hyperparams(read_yaml(cfg_path))
        return RunInfo(run, "legacy", read_yaml(cfg_path).get("algo"), raw, resolve(raw),
                       dict(args or {}))
    raw = read_hyperparams(cfg_path)
    return RunInfo(run, "ours", (args or {}).get("algo"), raw, resolve(raw), dict(args or {}))


def zip_timesteps(path) -> int:
    """``num_timesteps`` of an SB3 model zip, read without loading torch; :class:`RunError`
    naming the file if it is not a complete SB3 zip (truncated, empty, not a zip, or
    missing its ``data`` or ``policy.pth`` member, or failing its CRC check)."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            missing = {"data", "policy.pth"} - names
            if missing:
                raise RunError(f"{path} is not a complete SB3 model: no {sorted(missing)}")
            bad = z.testzip()
            if bad is not None:
                raise RunError(f"{path} is corrupt (CRC error in {bad})")
            data = json.loads(z.read("data"))
    except (zipfile.BadZipFile, OSError, EOFError, json.JSONDecodeError, ValueError) as e:
        if isinstance(e, RunError):
            raise
        raise RunError(f"{path} is not a readable SB3 model zip ({type(e).__name__}: {e})"
                       ) from None
    n = data.get("num_timesteps")
    if not isinstance(n, int):
        raise RunError(f"{path}: its data has no num_timesteps")
    return n


def load_pickle(path, what: str):
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return pickle.load(f)  # noqa: S301 (the run's own files, as SB3 loads them)
    except FileNotFoundError:
        raise RunError(f"missing {what}: {path}") from None
    except Exception as e:
        raise RunError(f"{what} {path} is corrupt ({type(e).__name__}: {e})") from None


@dataclass
class Checked:
    """A model set that passed :func:`check_set`, with its statistics already loaded."""
    ms: ModelSet
    info: RunInfo
    timesteps: int
    vecnormalize: object | None    # the unpickled VecNormalize (venv not set)
    replay_buffer: object | None


def check_set(ms: ModelSet, *, need_replay_buffer: bool | None = None) -> Checked:
    """Everything a resume or an evaluation needs from ``ms``, loaded and checked, or a
    :class:`RunError` saying what is missing or corrupt.  The replay buffer is loaded
    for off-policy runs unless ``need_replay_buffer`` is False."""
    if not ms.model.is_file():
        raise RunError(f"no model at {ms.model}")
    info = read_run(ms)
    steps = zip_timesteps(ms.model)
    vn = None
    if info.normalized:
        if not ms.vecnormalize.is_file():
            raise RunError(
                f"{ms.model} was trained with VecNormalize but its statistics "
                f"{ms.vecnormalize} are missing; without them the policy would see "
                f"observations on another scale (refusing rather than starting fresh ones)")
        vn = load_pickle(ms.vecnormalize, "VecNormalize statistics")
        if not hasattr(vn, "obs_rms"):
            raise RunError(f"{ms.vecnormalize} holds no VecNormalize statistics")
    rb = None
    if need_replay_buffer is None:
        need_replay_buffer = (info.algo or "") in OFF_POLICY
    if need_replay_buffer:
        rb = load_pickle(ms.replay_buffer, "replay buffer")
        if not hasattr(rb, "observations"):
            raise RunError(f"{ms.replay_buffer} holds no replay buffer")
    return Checked(ms, info, steps, vn, rb)


def candidates(run) -> list[ModelSet]:
    """Every model set of a run folder, newest (most timesteps) first; unreadable zips
    sort last.  Hidden files (``.NAME.XXXX.zip``: an atomic write cut short) are skipped."""
    run = Path(run)
    sets = []
    if (run / "model.zip").is_file():
        sets.append(model_set(run / "model.zip"))
    for p in sorted((run / "checkpoints").glob("*_steps.zip")):
        if not p.name.startswith("."):
            sets.append(model_set(p))
    if (run / "best" / "best_model.zip").is_file():
        sets.append(model_set(run / "best" / "best_model.zip"))

    def key(ms):
        try:
            return (zip_timesteps(ms.model), ms.kind != "best")
        except RunError:
            return (-1, False)

    return sorted(sets, key=key, reverse=True)


def newest_complete(run, *, log=print) -> Checked:
    """The newest model set of ``run`` whose model and companions are all readable,
    skipping (and reporting through ``log``) incomplete or corrupt ones."""
    problems = []
    for ms in candidates(run):
        try:
            return check_set(ms)
        except RunError as e:
            problems.append(str(e))
            log(f"skipping {ms.model}: {e}")
    detail = "; ".join(problems) if problems else "it holds no model.zip, best/ or checkpoints/"
    raise RunError(f"no complete model to resume in {run}: {detail}")


def save_model_set(model, ms: ModelSet, *, replay_buffer: bool) -> None:
    """Save ``model`` (and its VecNormalize, replay buffer) as the set ``ms``, atomically,
    companions first so that the zip's existence vouches for them (module docstring)."""
    vn = model.get_vec_normalize_env()
    if vn is not None:
        with atomic_write(ms.vecnormalize) as tmp:
            vn.save(str(tmp))
    if replay_buffer and getattr(model, "replay_buffer", None) is not None:
        with atomic_write(ms.replay_buffer) as tmp:
            model.save_replay_buffer(str(tmp))
    with atomic_write(ms.model) as tmp:
        model.save(str(tmp))


# --- first-generation run folders ------------------------------------------------------

def legacy_hyperparams(cfg: dict) -> dict:
    """The hyperparameters of a first-generation ``config.yml`` (``algo`` at the top,
    callables stringified as ``<function ...>``/``<class ...>``), as loadable strings.

    A stringified schedule becomes ``lin_X`` with ``X`` from the project's YAML for that
    algo (the only schedule the first generation wrote), and a stringified class in
    ``policy_kwargs`` becomes the import-path expression; both are checked against the
    model file when it loads (SB3 restores the policy from the zip itself)."""
    from agents.rl import HYPERPARAMS

    cfg = dict(cfg)
    algo = cfg.pop("algo", "ppo")
    for k in ("env_id",):
        cfg.pop(k, None)
    shipped = read_hyperparams(HYPERPARAMS / f"{algo}.yml")
    for key in MODEL_KEYS_WITH_SCHEDULES:
        if isinstance(cfg.get(key), str) and cfg[key].startswith("<function"):
            cfg[key] = shipped.get(key)
    pk = cfg.get("policy_kwargs")
    if isinstance(pk, dict):
        cfg["policy_kwargs"] = _policy_kwargs_string(pk)
    norm = cfg.get("normalize")
    if isinstance(norm, dict):
        cfg["normalize"] = "dict(" + ", ".join(f"{k}={v!r}" for k, v in norm.items()) + ")"
    return cfg


def _policy_kwargs_string(pk) -> str:
    def expr(v):
        if isinstance(v, str):
            m = re.fullmatch(r"<class '([\w.]+)\.(\w+)'>", v)
            if m:
                return f"importlib.import_module({m[1]!r}).{m[2]}"
            return repr(v)
        if isinstance(v, dict):
            return "dict(" + ", ".join(f"{k}={expr(x)}" for k, x in v.items()) + ")"
        if isinstance(v, list):
            return "[" + ", ".join(expr(x) for x in v) + "]"
        return repr(v)

    return expr(pk)


def migrate_legacy(run) -> bool:
    """Rewrite a first-generation run folder in the current format, in place (atomic
    writes).  Returns False if it already is current.  The model and statistics files are
    untouched: only ``config.yml`` and ``args.yml`` change."""
    run = Path(run)
    if _layout(run) != "legacy":
        return False
    old = read_yaml(run / "config.yml")
    raw = legacy_hyperparams(old)
    resolve(raw)  # refuse to write what cannot be read back
    args = read_yaml(run / "args.yml") if (run / "args.yml").is_file() else {}
    args = dict(args or {})
    args["algo"] = old.get("algo", args.get("algo", "ppo"))
    # The first generation recorded a scratch hyperparameter file; config.yml is the record.
    args.pop("hyperparams", None)
    args["conf_file"] = None
    atomic_write_text(run / "config.yml", "# migrated by python -m agents.runs migrate\n"
                      + dump_yaml({ENV_ID: raw}))
    atomic_write_text(run / "args.yml", dump_yaml(args))
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.runs",
                                 description="Run-folder tools.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    mig = sub.add_parser("migrate", help="rewrite first-generation run folders in place")
    mig.add_argument("runs", nargs="+")
    show = sub.add_parser("newest", help="print the newest complete model of a run")
    show.add_argument("run")
    args = ap.parse_args(argv)
    if args.cmd == "migrate":
        for r in args.runs:
            if not (Path(r) / "config.yml").is_file():
                ap.error(f"{r} is not a run folder (no config.yml)")
        for r in args.runs:
            print(f"{r}: {'migrated' if migrate_legacy(r) else 'already current'}")
        return 0
    try:
        c = newest_complete(args.run)
    except RunError as e:
        ap.error(str(e))
    print(f"{c.ms.model} ({c.timesteps} steps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
