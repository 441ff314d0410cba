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
* rl-zoo3 reads pickles (the zip's ``:serialized:`` entries, ``vecnormalize.pkl``); this
  project reads none.  The export writes them anew from what the run folder says as
  data: the zip's pickled entries from ``config.yml`` (``agents.runs.model_zip``: the
  ones its loader supplies), ``vecnormalize.pkl`` from ``vecnormalize.npz``.  No pickle
  of the source is read or passed on; the network's weights (``policy.pth``) are copied
  unchanged.
* ``args.yml`` is written in rl-zoo3's form (enjoy reads ``env_kwargs`` from it, and
  they override ``config.yml``'s); the run's own ``args.yml`` is servo-train's.

Everything is checked before anything is written (the set as ``evaluate.py`` checks it,
its manifest included; :func:`zoo_refusal`), the experiment is built in a hidden sibling
folder and renamed into place: a refused or failed export leaves ``--out`` as it was.
A residual run (``agents.learning.residual``) is refused: its wrapper drives the native
``ServoTuningVecEnv``, and rl-zoo3 builds ``gym.make`` envs in a ``DummyVecEnv``.
"""

from __future__ import annotations

import os
import pickle
import shutil
import tempfile
from collections import OrderedDict
from pathlib import Path

import yaml

from agents.cards.sources import CardError
from agents.common.registry import ALGOS
from agents.runs.errors import RunError
from agents.runs.model_set import Checked, RunInfo, check_set, model_set
from agents.runs.model_zip import custom_objects, rewrite_pickles, zip_data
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


def zoo_refusal(info: RunInfo) -> str | None:
    """Why the run of ``info`` cannot run under rl-zoo3, or ``None`` if it can."""
    if info.env_id != ENV_ID:
        return f"it was trained on {info.env_id}; rl-zoo3's export here is of {ENV_ID}"
    if info.resolved.residual is not None:
        return (
            "it is a residual run, and its policy sees the observations of "
            "agents.learning.residual.ResidualTuning, a wrapper of the native "
            "ServoTuningVecEnv that rl-zoo3's env stack (gym.make envs in a DummyVecEnv) "
            "cannot hold; evaluate it with evaluate.py or LearnedPolicy"
        )
    if info.algo not in ALGOS:
        return f"its args.yml names no algorithm of {ALGOS}"
    return None


def _check_out(out: Path, log: Path) -> None:
    """``out`` must be (or be creatable as) a folder without the experiment's ``log``."""
    ancestor = out
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise CardError(f"--out: {ancestor} is not a folder")
    if log.exists():
        raise CardError(f"{log} exists already (another --exp-id, or remove it)")


def _files(checked: Checked, header: str) -> dict[str, bytes]:
    """The experiment's files, by role (:func:`zoo_paths`), built in memory."""
    from stable_baselines3.common.vec_env import VecFrameStack

    from agents.learning.rl import algo_class, wrap_checked
    from servo_env.envs.sb3 import ServoTuningVecEnv

    info = checked.info
    raw = checked.ms.model.read_bytes()
    try:
        probe = ServoTuningVecEnv(num_envs=1, **info.resolved.env_kwargs)
    except (TypeError, ValueError) as e:
        raise CardError(f"{info.run}: config.yml's env_kwargs: {e}") from None
    policy_env = wrap_checked(checked, probe)
    objs = custom_objects(
        zip_data(raw, str(checked.ms.model)),
        info,
        algo_class(str(info.algo)),
        policy_env.observation_space,
        policy_env.action_space,
    )
    files = {
        "model": rewrite_pickles(raw, objs, str(checked.ms.model)),
        "config": _dump(header, zoo_hyperparams(info)).encode(),
        "args": _dump(header, zoo_args(info)).encode(),
    }
    if checked.vecnormalize is not None:
        k = info.resolved.frame_stack
        stacked = VecFrameStack(probe, k) if k > 1 else probe
        # rl-zoo3's format: the pickled VecNormalize (VecNormalize.save), of our numbers
        files["vecnormalize"] = pickle.dumps(checked.vecnormalize.wrap(stacked))
    return files


def zoo_export(run, out, exp_id: int = 1) -> dict[str, Path]:
    """Write the run folder ``run`` as experiment ``exp_id`` of an rl-zoo3 log folder ``out``.

    Returns the paths written (:func:`zoo_paths`).  :class:`CardError`, with nothing
    written, if ``run`` is not a servo-train run folder whose set passes ``check_set``
    (manifest, statistics, a whole zip), if rl-zoo3 cannot run it (:func:`zoo_refusal`),
    or if ``out`` is not a folder or holds the experiment already.
    """
    run = Path(run)
    if run.suffix == ".zip":
        run = run.parent
    try:
        ms = model_set(run / "model.zip")
        if ms.layout != "ours" or not ms.exists:
            raise CardError(f"{run} is not a servo-train run folder (model.zip, config.yml)")
        checked = check_set(ms, need_replay_buffer=False)
    except RunError as e:
        raise CardError(str(e)) from None
    why = zoo_refusal(checked.info)
    if why:
        raise CardError(f"zoo-export refuses {run}: {why}")
    paths = zoo_paths(Path(out), str(checked.info.algo), exp_id)
    _check_out(Path(out), paths["log"])
    header = f"exported by python -m agents.cards zoo-export from {run.as_posix()}"
    try:
        files = _files(checked, header)
    except RunError as e:
        raise CardError(str(e)) from None
    log = paths["log"]
    try:
        log.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{log.name}.", dir=log.parent))
    except OSError as e:
        raise CardError(f"--out: cannot write in {log.parent}: {e}") from None
    try:
        for role, body in files.items():
            dst = tmp / paths[role].relative_to(log)
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(body)
        os.rename(tmp, log)  # fails if log appeared meanwhile: never mixed with another
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise CardError(f"--out: cannot write {log}: {e}") from None
    return {"log": log, **{role: paths[role] for role in files}}


def enjoy_command(out: str, algo: str, exp_id: int, n_timesteps: int) -> str:
    """The ``rl_zoo3.enjoy`` command line that runs experiment ``exp_id`` of ``out``."""
    return (
        f".venv/bin/python -m rl_zoo3.enjoy --algo {algo} --env {ENV_ID} "
        f"--gym-packages servo_env -f {out} --exp-id {exp_id} --num-threads 1 "
        f"--no-render --deterministic -n {n_timesteps}"
    )
