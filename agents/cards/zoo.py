"""A shipped run in rl-zoo3's log layout, for ``python -m rl_zoo3.enjoy``.

``rl_zoo3.enjoy -f DIR --algo ALGO --env ENV_ID --exp-id N`` reads::

    DIR/ALGO/ENV_N/ENV.zip                  the model (ENV: the id with "/" made "-")
    DIR/ALGO/ENV_N/ENV/config.yml           the hyperparameters, yaml.dump of an OrderedDict
    DIR/ALGO/ENV_N/ENV/args.yml             the command line; enjoy needs its env_kwargs
    DIR/ALGO/ENV_N/ENV/vecnormalize.pkl     if config.yml's normalize is set

and builds the env as ``rl_zoo3.utils.create_test_env`` does: ``env_wrapper`` around each
env, then ``VecNormalize`` with the saved statistics, then ``VecFrameStack(frame_stack)``.
Three things of a servo-train run folder do not fit that as they are, and the export
changes them (everything else is copied byte for byte):

* servo-train stacks the frames *before* normalising (its statistics cover the whole
  stack, ``frame_stack`` x the frame), rl-zoo3 normalises each frame and stacks after.
  A normalised run's ``frame_stack`` therefore becomes the ``env_wrapper``
  ``FrameStackObservation(stack_size, padding_type="zero")`` + ``FlattenObservation``
  (gymnasium's), which stacks inside each env exactly as SB3's ``VecFrameStack`` does
  (oldest frame first, zeros before the first), ahead of ``VecNormalize``.
* The shipped models pickled their features extractor under its pre-0.2 module path
  ``agents.features``; the zip's ``policy_kwargs`` are re-pickled with the current path
  (``agents.runs.legacy.MOVED_MODULES``), since enjoy loads without the project's
  ``custom_objects``.  The network's weights (``policy.pth``) are copied unchanged.
* ``args.yml`` is written in rl-zoo3's form (enjoy reads ``env_kwargs`` from it, and
  they override ``config.yml``'s); the run's own ``args.yml`` is servo-train's.
"""

from __future__ import annotations

import shutil
from collections import OrderedDict
from pathlib import Path

import yaml

from agents.cards.sources import CardError
from agents.runs.errors import RunError
from agents.runs.legacy import copy_renamed
from agents.runs.model_set import RunInfo, model_set, read_run
from servo_env import ENV_ID

ZOO_ENV = ENV_ID.replace("/", "-")  # huggingface_sb3's EnvironmentName of the id
FRAME_STACK = "gymnasium.wrappers.FrameStackObservation"
FLATTEN = "gymnasium.wrappers.FlattenObservation"


def zoo_paths(out: Path, algo: str, exp_id: int) -> dict[str, Path]:
    """Where enjoy looks for each file of experiment ``exp_id`` under ``out``."""
    log = Path(out) / algo / f"{ZOO_ENV}_{exp_id}"
    params = log / ZOO_ENV
    return {
        "log": log,
        "model": log / f"{ZOO_ENV}.zip",
        "config": params / "config.yml",
        "args": params / "args.yml",
        "vecnormalize": params / "vecnormalize.pkl",
    }


def zoo_hyperparams(info: RunInfo) -> OrderedDict:
    """The run's hyperparameters as rl-zoo3 saves them, the frame stack moved if needed."""
    hp = dict(info.hyperparams)
    for key in ("env_wrapper", "vec_env_wrapper"):
        if key in hp:
            raise CardError(f"{info.run}: config.yml already sets {key}")
    k = info.resolved.frame_stack
    if info.normalized and k > 1:
        hp.pop("frame_stack")
        hp["env_wrapper"] = [
            {FRAME_STACK: {"stack_size": k, "padding_type": "zero"}},
            FLATTEN,
        ]
    return OrderedDict(sorted(hp.items()))


def zoo_args(info: RunInfo) -> OrderedDict:
    """An rl-zoo3 ``args.yml``: the keys enjoy and ``agents.runs`` read, sorted as zoo does."""
    args = {
        "algo": info.algo,
        "env": ENV_ID,
        "env_kwargs": dict(info.resolved.env_kwargs),
        "gym_packages": ["servo_env"],
        "seed": info.args.get("seed"),
    }
    return OrderedDict(sorted(args.items()))


def _dump(header: str, doc: OrderedDict) -> str:
    # yaml.dump, not safe_dump: rl-zoo3 writes (and reads back) the OrderedDict tag
    return f"# {header}\n" + yaml.dump(doc)


def zoo_export(run, out, exp_id: int = 1) -> dict[str, Path]:
    """Write the run folder ``run`` as experiment ``exp_id`` of an rl-zoo3 log folder ``out``.

    Returns the paths written (:func:`zoo_paths`); :class:`CardError` if ``run`` is not a
    servo-train run folder or the experiment's folder exists already.
    """
    run = Path(run)
    if run.suffix == ".zip":
        run = run.parent
    try:
        ms = model_set(run / "model.zip")
        if ms.layout != "ours" or not ms.exists:
            raise CardError(f"{run} is not a servo-train run folder (model.zip, config.yml)")
        info = read_run(ms)
    except RunError as e:
        raise CardError(str(e)) from None
    if info.algo is None:
        raise CardError(f"{run}/args.yml names no algorithm")
    paths = zoo_paths(out, info.algo, exp_id)
    if paths["log"].exists():
        raise CardError(f"{paths['log']} exists already (another --exp-id, or remove it)")
    paths["config"].parent.mkdir(parents=True)
    header = f"exported by python -m agents.cards zoo-export from {run.as_posix()}"
    copy_renamed(ms.model, paths["model"])
    paths["config"].write_text(_dump(header, zoo_hyperparams(info)), encoding="utf-8")
    paths["args"].write_text(_dump(header, zoo_args(info)), encoding="utf-8")
    written = {k: p for k, p in paths.items() if k != "vecnormalize"}
    if info.normalized:
        if not ms.vecnormalize.is_file():
            raise CardError(f"{ms.vecnormalize} is missing (the run normalises)")
        shutil.copyfile(ms.vecnormalize, paths["vecnormalize"])
        written["vecnormalize"] = paths["vecnormalize"]
    return written


def enjoy_command(out: str, algo: str, exp_id: int, n_timesteps: int) -> str:
    """The ``rl_zoo3.enjoy`` command line that runs experiment ``exp_id`` of ``out``."""
    return (
        f".venv/bin/python -m rl_zoo3.enjoy --algo {algo} --env {ENV_ID} "
        f"--gym-packages servo_env -f {out} --exp-id {exp_id} --num-threads 1 "
        f"--no-render --deterministic -n {n_timesteps}"
    )
