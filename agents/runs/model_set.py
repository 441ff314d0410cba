"""Run folders: what a training run leaves behind, and how every tool reads it back.

A run folder written by ``servo-train`` (``agents/learning/train.py``)::

    RUN/config.yml         {ENV_ID: hyperparameters}, exactly as given (schedules such as
                           ``lin_5e-4`` and ``policy_kwargs`` stay the strings they were),
                           with the CLI's overrides and ``env_kwargs`` (the env options)
                           folded in: loadable by ``servo-train --conf-file`` and by
                           ``python -m rl_zoo3.train -conf``
    RUN/args.yml           the command line (algo, seed, frequencies, ...)
    RUN/model.zip          the final model (or the one saved on SIGINT/SIGTERM)
    RUN/vecnormalize.npz   its VecNormalize statistics, as data (agents.runs.statistics)
    RUN/replay_buffer.npz  its replay buffer, as data (off-policy; agents.runs.replay_buffer)
    RUN/best/              best_model.zip + the same companions, at the best validation
    RUN/checkpoints/       ALGO_N_steps.zip + ALGO_vecnormalize_N_steps.npz
                           (+ ALGO_replay_buffer_N_steps.npz): SB3's CheckpointCallback names,
                           with the companions' .pkl made .npz
    RUN/*.manifest.json    one per model set: its files' SHA-256 (see below)
    RUN/evaluations.npz    validation returns (EvalCallback's keys)
    RUN/train_stats.json   wall time, steps, steps/s, whether interrupted
    RUN/tb/                TensorBoard

Every model is saved by :func:`save_model_set`: companions first, the model's zip, then
the set's manifest ``NAME.manifest.json`` (the SHA-256 of each file of the set), each
through ``servo_env.common.fileio.atomic_write``.  No file is ever half-written, and:

* a new set's zip exists only once its companions are complete;
* a set written over an older one (``best/`` at each new best, ``model.zip`` of an
  in-place resume) is refused by :func:`check_set` until its new manifest is written: in
  between, the files on disk no longer match the old manifest.  A set without a manifest
  (written before 0.2.1) gets one before it is overwritten, so the same holds for it.

A kill at any moment therefore leaves either a set that passes :func:`check_set` or one
that is refused, never a model paired with another model's statistics; the newest
complete set is what :func:`newest_complete` finds.

Nothing of a run folder is unpickled on reading it: the statistics and the replay buffer
are ``.npz`` read with ``allow_pickle=False``, ``config.yml`` is YAML read safely, and the
model zip's pickled entries are supplied from ``config.yml``
(``agents.runs.model_zip``).  A set whose companions are still SB3's pickles
(``vecnormalize.pkl``, ``replay_buffer.pkl``: saved before 0.3, or by rl-zoo3) is refused
with :class:`PickledRunError`, naming ``python -m agents.runs migrate RUN --trust``, which
converts them once for whoever trusts the folder.

:func:`model_set` maps any model of a run -- final, ``best/``, ``checkpoints/`` -- to the
statistics saved with *that* model.  It also reads rl-zoo3's layout
(``logs/ALGO/ENV_1/{ENV.zip, best_model.zip, rl_model_N_steps.zip, ENV/config.yml,
ENV/vecnormalize.pkl}``) and the first-generation folders of this project (``config.yml``
with ``algo`` at its top, stringified callables; :func:`migrate_legacy` rewrites them).
In rl-zoo3's layout the statistics are read from ``ENV/vecnormalize.npz``, which
``migrate --trust`` writes beside zoo's ``vecnormalize.pkl``.
"""

from __future__ import annotations

import json
import re
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path

import yaml

from agents.runs.errors import RunError
from agents.runs.hyperparams import Resolved, read_hyperparams, resolve
from agents.runs.legacy import legacy_hyperparams
from agents.runs.manifest import verify_manifest, write_manifest
from agents.runs.replay_buffer import read_buffer, save_buffer
from agents.runs.statistics import NormStats, read_stats
from agents.runs.zoo_yaml import read_yaml
from servo_env import ENV_ID, LEGACY_ENV_ID, TRACKING_ID
from servo_env.common.fileio import atomic_write

OFF_POLICY = ("sac",)
MIGRATE = "python -m agents.runs migrate {run} --trust"
CHECKPOINT = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps$")


@dataclass
class ModelSet:
    """One saved model and the files that belong to it."""

    model: Path
    vecnormalize: Path
    replay_buffer: Path
    run: Path  # the run folder
    kind: str  # final / best / checkpoint
    layout: str  # ours / zoo / legacy

    @property
    def exists(self) -> bool:
        """Whether the model's zip exists."""
        return self.model.is_file()

    @property
    def manifest(self) -> Path:
        """``NAME.manifest.json`` beside the model's ``NAME.zip``: the set's hashes."""
        return self.model.with_name(self.model.stem + ".manifest.json")

    def pickled(self) -> list[Path]:
        """The companions that exist only as SB3's pickles (``NAME.pkl``, no ``NAME.npz``)."""
        return [
            p.with_suffix(".pkl")
            for p in (self.vecnormalize, self.replay_buffer)
            if not p.is_file() and p.with_suffix(".pkl").is_file()
        ]

    def files(self) -> dict[str, Path]:
        """The set's files that exist, by role (``model``, ``vecnormalize``, ...)."""
        roles = {
            "model": self.model,
            "vecnormalize": self.vecnormalize,
            "replay_buffer": self.replay_buffer,
        }
        return {k: p for k, p in roles.items() if p.is_file()}


@dataclass
class RunInfo:
    """What a run folder says about how its models were trained."""

    run: Path
    layout: str
    algo: str | None
    hyperparams: dict  # raw, as given
    resolved: Resolved
    args: dict
    env_id: str = ENV_ID  # the env its config.yml is keyed by

    @property
    def normalized(self) -> bool:
        """Whether the run normalised with ``VecNormalize`` (``normalize`` set)."""
        return self.resolved.normalize is not None


# rl-zoo3 names its folders after the env id with "/" made "-" (huggingface_sb3's
# EnvironmentName); runs made before 0.2 used the id ServoTuning-v0.
ZOO_NAMES = (ENV_ID.replace("/", "-"), LEGACY_ENV_ID)


def _zoo_params_dir(root: Path) -> Path | None:
    for name in ZOO_NAMES:
        d = root / name
        if (d / "config.yml").is_file():
            return d
    return None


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
            return ModelSet(
                p,
                folder / f"{pre}_vecnormalize_{n}_steps.npz",
                folder / f"{pre}_replay_buffer_{n}_steps.npz",
                folder,
                "checkpoint",
                "zoo",
            )
        kind = "best" if p.stem == "best_model" else "final"
        # rl-zoo3 keeps one vecnormalize.pkl, refreshed at each new best and at the end
        return ModelSet(
            p, zoo / "vecnormalize.npz", folder / "replay_buffer.npz", folder, kind, "zoo"
        )
    own = (folder / "config.yml").is_file()  # a run may itself be named best/checkpoints
    if folder.name == "checkpoints" and m and not own:
        pre, n = m["prefix"], m["steps"]
        return ModelSet(
            p,
            folder / f"{pre}_vecnormalize_{n}_steps.npz",
            folder / f"{pre}_replay_buffer_{n}_steps.npz",
            folder.parent,
            "checkpoint",
            layout_of(folder.parent),
        )
    if folder.name == "best" and not own:
        return ModelSet(
            p,
            folder / "vecnormalize.npz",
            folder / "replay_buffer.npz",
            folder.parent,
            "best",
            layout_of(folder.parent),
        )
    return ModelSet(
        p,
        folder / "vecnormalize.npz",
        folder / "replay_buffer.npz",
        folder,
        "final",
        layout_of(folder),
    )


def layout_of(run: Path) -> str:
    """``legacy`` for a first-generation run folder, else ``ours``.

    First-generation: a ``config.yml`` with ``algo`` at its top and no env id.
    """
    cfg = run / "config.yml"
    if not cfg.is_file():
        return "ours"
    try:
        doc = read_yaml(cfg)
    except (OSError, yaml.YAMLError):
        return "ours"
    return (
        "legacy"
        if isinstance(doc, dict)
        and "algo" in doc
        and ENV_ID not in doc
        and LEGACY_ENV_ID not in doc
        else "ours"
    )


def _read_mapping(path: Path, missing_ok: bool = False) -> dict:
    """The mapping in the YAML file ``path`` (``{}`` if absent and ``missing_ok``).

    :class:`RunError` naming the file if it cannot be read or is not a mapping.
    """
    if missing_ok and not path.exists():
        return {}
    try:
        doc = read_yaml(path)
    except (OSError, yaml.YAMLError) as e:
        raise RunError(f"cannot read {path}: {e}") from None
    if doc is None and missing_ok:
        return {}
    if not isinstance(doc, dict):
        raise RunError(f"{path} must hold a mapping; got {type(doc).__name__}")
    return dict(doc)


def read_run(ms: ModelSet) -> RunInfo:
    """The run's hyperparameters and arguments; :class:`RunError` if they are unreadable."""
    run = ms.run
    if ms.layout == "zoo":
        params = _zoo_params_dir(run)
        if params is None:
            raise RunError(f"{run} has no rl-zoo3 parameter folder {ZOO_NAMES[0]}/")
        cfg = _read_mapping(params / "config.yml")
        args = _read_mapping(params / "args.yml", missing_ok=True)
        raw = dict(cfg)
        if args.get("env_kwargs"):
            raw["env_kwargs"] = {**(raw.get("env_kwargs") or {}), **args["env_kwargs"]}
        return RunInfo(run, "zoo", args.get("algo"), raw, resolve(raw), dict(args))
    cfg_path = run / "config.yml"
    if not cfg_path.is_file():
        raise RunError(
            f"{ms.model} is not in a run folder: no config.yml in {run} (a run "
            f"folder holds config.yml beside model.zip, best/ and checkpoints/)"
        )
    args = _read_mapping(run / "args.yml", missing_ok=True)
    if ms.layout == "legacy":
        legacy = _read_mapping(cfg_path)
        raw = legacy_hyperparams(dict(legacy))
        return RunInfo(run, "legacy", legacy.get("algo"), raw, resolve(raw), args)
    # a run of ServoTracking (agents.learning.tracking) keys its config by that env's id
    env_id = TRACKING_ID if TRACKING_ID in _read_mapping(cfg_path) else ENV_ID
    raw = read_hyperparams(cfg_path, env_id)
    return RunInfo(run, "ours", args.get("algo"), raw, resolve(raw), args, env_id)


def zip_timesteps(path) -> int:
    """``num_timesteps`` of an SB3 model zip, read without loading torch.

    :class:`RunError` naming the file if it is not a complete SB3 zip (truncated, empty,
    not a zip, or missing its ``data`` or ``policy.pth`` member, or failing its CRC check).
    """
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
        raise RunError(
            f"{path} is not a readable SB3 model zip ({type(e).__name__}: {e})"
        ) from None
    n = data.get("num_timesteps")
    if not isinstance(n, int):
        raise RunError(f"{path}: its data has no num_timesteps")
    return n


class PickledRunError(RunError):
    """A model set whose companions are SB3's pickles: refused, naming ``migrate --trust``."""


def refuse_pickles(ms: ModelSet) -> None:
    """:class:`PickledRunError` if a companion of ``ms`` exists only as a pickle."""
    pickled = ms.pickled()
    if pickled:
        run = ms.run if ms.layout != "zoo" else ms.model.parent
        raise PickledRunError(
            f"{', '.join(str(p) for p in pickled)}: pickled (SB3's format: rl-zoo3's, and "
            f"this project's before 0.3); loading a pickle runs whatever it names, so it "
            f"is not read. If you trust the folder, convert it once with: "
            f"{MIGRATE.format(run=run)}"
        )


@dataclass
class Checked:
    """A model set that passed :func:`check_set`, with its statistics already loaded."""

    ms: ModelSet
    info: RunInfo
    timesteps: int
    vecnormalize: NormStats | None  # the statistics (NormStats.wrap builds the wrapper)
    replay_buffer: dict | None  # the replay buffer's arrays (replay_buffer.restore)


def check_set(ms: ModelSet, *, need_replay_buffer: bool | None = None) -> Checked:
    """Everything a resume or an evaluation needs from ``ms``, loaded and checked.

    Or a :class:`RunError` saying what is missing or corrupt.  The replay buffer is loaded
    for off-policy runs unless ``need_replay_buffer`` is False.
    """
    if not ms.model.is_file():
        raise RunError(f"no model at {ms.model}")
    refuse_pickles(ms)
    info = read_run(ms)
    if info.normalized and not ms.vecnormalize.is_file():
        raise RunError(
            f"{ms.model} was trained with VecNormalize but its statistics "
            f"{ms.vecnormalize} are missing; without them the policy would see "
            f"observations on another scale (refusing rather than starting fresh ones)"
        )
    verify_manifest(ms.manifest, ms.files(), str(ms.model))
    steps = zip_timesteps(ms.model)
    vn = read_stats(ms.vecnormalize) if info.normalized else None
    if need_replay_buffer is None:
        need_replay_buffer = (info.algo or "") in OFF_POLICY
    rb = read_buffer(ms.replay_buffer) if need_replay_buffer else None
    return Checked(ms, info, steps, vn, rb)


def candidates(run) -> list[ModelSet]:
    """Every model set of a run folder, newest (most timesteps) first.

    Unreadable zips sort last.  Hidden files (``.NAME.XXXX.zip``: an atomic write cut
    short) are skipped.
    """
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
    """The newest model set of ``run`` whose model and companions are all readable.

    Incomplete or corrupt ones are skipped (and reported through ``log``).
    """
    problems = []
    for ms in candidates(run):
        try:
            return check_set(ms)
        except PickledRunError:
            raise  # not debris: the whole folder is in the old format
        except RunError as e:
            problems.append(str(e))
            log(f"skipping {ms.model}: {e}")
    detail = "; ".join(problems) if problems else "it holds no model.zip, best/ or checkpoints/"
    raise RunError(f"no complete model to resume in {run}: {detail}")


def copy_set(src: ModelSet, dst: ModelSet) -> None:
    """Copy the set ``src`` to the paths of ``dst``: companions, zip, manifest, as a save."""
    targets = {
        "model": dst.model,
        "vecnormalize": dst.vecnormalize,
        "replay_buffer": dst.replay_buffer,
    }
    files = src.files()
    for role in sorted(files, key=lambda r: r == "model"):  # the zip last
        with atomic_write(targets[role]) as tmp:
            shutil.copyfile(files[role], tmp)
    write_manifest(dst.manifest, dst.files())


def save_model_set(model, ms: ModelSet, *, replay_buffer: bool) -> None:
    """Save ``model`` (and its VecNormalize, replay buffer) as the set ``ms``, atomically.

    Companions first, then the zip, then the manifest (module docstring).  A set being
    overwritten that has no manifest gets one first, so that a kill mid-way is detected.
    """
    if ms.model.is_file() and not ms.manifest.is_file():
        write_manifest(ms.manifest, ms.files())
    vn = model.get_vec_normalize_env()
    if vn is not None:
        with atomic_write(ms.vecnormalize) as tmp:
            NormStats.of(vn).save(tmp)
    if replay_buffer and getattr(model, "replay_buffer", None) is not None:
        with atomic_write(ms.replay_buffer) as tmp:
            save_buffer(model.replay_buffer, tmp)
    with atomic_write(ms.model) as tmp:
        model.save(str(tmp))
    write_manifest(ms.manifest, ms.files())
