"""Rewriting an older run folder in the current format: ``python -m agents.runs migrate``.

* :func:`migrate_legacy` -- a first-generation ``config.yml`` (``algo`` at its top);
* :func:`convert_pickles` -- statistics and replay buffers pickled by SB3 (before 0.3, or
  by rl-zoo3) become ``.npz``; with ``--trust`` only, since it unpickles them.
"""

from __future__ import annotations

import base64
import io
import json
import re
import zipfile
from pathlib import Path

from agents.runs.errors import RunError
from agents.runs.hyperparams import resolve
from agents.runs.legacy import RenamingUnpickler, legacy_hyperparams
from agents.runs.manifest import verify_manifest, write_manifest
from agents.runs.model_set import ModelSet, layout_of, model_set, read_run
from agents.runs.replay_buffer import save_buffer
from agents.runs.statistics import NormStats
from agents.runs.zoo_yaml import dump_yaml, read_yaml
from servo_env import ENV_ID
from servo_env.common.fileio import atomic_write, atomic_write_text

# SB3's CheckpointCallback names of a checkpoint's companions
CHECKPOINT_COMPANION = {
    kind: re.compile(rf".+_{kind}_\d+_steps\.pkl") for kind in ("vecnormalize", "replay_buffer")
}


def migrate_legacy(run) -> bool:
    """Rewrite a first-generation run folder in the current format, in place (atomic writes).

    Returns False if it already is current.  The model and statistics files are
    untouched: only ``config.yml`` and ``args.yml`` change.
    """
    run = Path(run)
    if layout_of(run) != "legacy":
        return False
    old = read_yaml(run / "config.yml")
    if not isinstance(old, dict):  # layout_of() found a mapping there
        raise ValueError(f"{run / 'config.yml'} must hold a mapping; got {type(old).__name__}")
    raw = legacy_hyperparams(old)
    resolve(raw)  # refuse to write what cannot be read back
    args_doc = (read_yaml(run / "args.yml") if (run / "args.yml").is_file() else None) or {}
    if not isinstance(args_doc, dict):
        raise ValueError(f"{run / 'args.yml'} must hold a mapping; got {type(args_doc).__name__}")
    args = dict(args_doc)
    args["algo"] = old.get("algo", args.get("algo", "ppo"))
    # The first generation recorded a scratch hyperparameter file; config.yml is the record.
    args.pop("hyperparams", None)
    args["conf_file"] = None
    atomic_write_text(
        run / "config.yml",
        "# migrated by python -m agents.runs migrate\n" + dump_yaml({ENV_ID: raw}),
    )
    atomic_write_text(run / "args.yml", dump_yaml(args))
    return True


def _kind(pkl: Path) -> str | None:
    """``vecnormalize`` / ``replay_buffer`` for SB3's and rl-zoo3's names of them, else None."""
    for kind in ("vecnormalize", "replay_buffer"):
        if pkl.name == f"{kind}.pkl" or CHECKPOINT_COMPANION[kind].fullmatch(pkl.name):
            return kind
    return None


def pickled_companions(run) -> list[Path]:
    """The statistics and replay buffers of ``run`` still pickled (no ``.npz`` beside them)."""
    return sorted(
        p
        for p in Path(run).rglob("*.pkl")
        if not p.name.startswith(".") and _kind(p) and not p.with_suffix(".npz").is_file()
    )


def _sets(run: Path) -> list[ModelSet]:
    return [model_set(z) for z in sorted(run.rglob("*.zip")) if not z.name.startswith(".")]


def _trusted_policy_kwargs(zip_path: Path) -> dict | None:
    """The zip's pickled ``policy_kwargs``, unpickled (``--trust`` only), or None if absent."""
    with zipfile.ZipFile(zip_path) as z:
        data = json.loads(z.read("data"))
    pk = data.get("policy_kwargs")
    if not isinstance(pk, dict) or ":serialized:" not in pk:
        return None
    raw = base64.b64decode(pk[":serialized:"].encode())
    return RenamingUnpickler(io.BytesIO(raw)).load()  # the owner's consent: --trust


def convert_pickles(run, log=print) -> list[Path]:
    """Convert ``run``'s pickled statistics and replay buffers to ``.npz``, trusting them.

    ``python -m agents.runs migrate RUN --trust``: each ``*vecnormalize*.pkl`` /
    ``*replay_buffer*.pkl`` is unpickled (its owner vouched for it: this is the one place
    a pickle is read) and written as ``.npz`` (``agents.runs.statistics``,
    ``agents.runs.replay_buffer``) beside it; in this project's layout the pickle is then
    removed, in rl-zoo3's it stays (rl-zoo3 reads it).  A set with a manifest gets the
    manifest of its new files, and only if its old files matched the old one.  First,
    each model zip's pickled ``policy_kwargs`` must be ``config.yml``'s (the loader takes
    them from there): a :class:`RunError` otherwise, before anything is written.  The
    zips are not touched.  Returns the ``.npz`` files written.
    """
    run = Path(run)
    sets = _sets(run)
    for ms in sets:
        if not ms.exists:
            continue
        info = read_run(ms)
        try:
            saved = _trusted_policy_kwargs(ms.model)
        except Exception as e:
            raise RunError(f"{ms.model}: its policy_kwargs do not unpickle ({e})") from None
        want = dict(info.resolved.model_kwargs.get("policy_kwargs") or {})
        if saved is not None:
            saved.pop("device", None)
            saved.pop("use_sde", None)
            if saved != want:
                raise RunError(
                    f"{ms.model} was trained with policy_kwargs {saved}, its config.yml "
                    f"gives {want}: the loader builds the policy from config.yml, so fix it"
                )
        old = {
            role: p.with_suffix(".pkl") if role != "model" else p
            for role, p in {
                "model": ms.model,
                "vecnormalize": ms.vecnormalize,
                "replay_buffer": ms.replay_buffer,
            }.items()
            if (p.with_suffix(".pkl") if role != "model" else p).is_file()
        }
        if ms.pickled():
            verify_manifest(ms.manifest, old, str(ms.model))
    written = []
    zoo = {ms.vecnormalize.with_suffix(".pkl") for ms in sets if ms.layout == "zoo"}
    for pkl in pickled_companions(run):
        with open(pkl, "rb") as f:
            obj = RenamingUnpickler(f).load()  # the owner's consent: --trust
        npz = pkl.with_suffix(".npz")
        with atomic_write(npz) as tmp:
            if _kind(pkl) == "vecnormalize":
                NormStats.of(obj).save(tmp)
            else:
                save_buffer(obj, tmp)
        written.append(npz)
        if pkl not in zoo:
            pkl.unlink()
        log(f"{pkl}: converted to {npz.name}")
    for ms in sets:
        if ms.manifest.is_file() and ms.exists:
            write_manifest(ms.manifest, ms.files())
    return written
