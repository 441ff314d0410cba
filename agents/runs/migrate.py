"""Rewriting a first-generation run folder in the current format."""

from __future__ import annotations

from pathlib import Path

from agents.runs.hyperparams import resolve
from agents.runs.legacy import legacy_hyperparams
from agents.runs.model_set import layout_of
from agents.runs.zoo_yaml import dump_yaml, read_yaml
from servo_env import ENV_ID
from servo_env.common.fileio import atomic_write_text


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
