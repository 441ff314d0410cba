"""First-generation run folders of this project, and models saved before the re-layout.

A first-generation ``config.yml`` has ``algo`` at its top and callables stringified;
:func:`agents.runs.migrate.migrate_legacy` rewrites such a folder in the current format.
Models saved before 0.2 pickled their features extractor under its old module path
(``agents.features``); :func:`moved_custom_objects` reads such a zip's
``policy_kwargs`` with the module renamed, for SB3's ``load(custom_objects=...)``.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import re
import zipfile

from agents.common.paths import HYPERPARAMS
from agents.runs.hyperparams import MODEL_KEYS_WITH_SCHEDULES, read_hyperparams

# Modules renamed in 0.2 (the layered packages): old import path -> new.
MOVED_MODULES = {"agents.features": "agents.learning.features"}


class _RenamingUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        return super().find_class(MOVED_MODULES.get(module, module), name)


def moved_custom_objects(path) -> dict:
    """``{"policy_kwargs": ...}`` for a model zip whose ``policy_kwargs`` name a moved module.

    The modules are :data:`MOVED_MODULES`; the kwargs are unpickled with the new path.
    ``{}`` for any other zip.
    """
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    pk = data.get("policy_kwargs")
    if not isinstance(pk, dict) or ":serialized:" not in pk:
        return {}
    raw = base64.b64decode(pk[":serialized:"].encode())
    if not any(old.encode() in raw for old in MOVED_MODULES):
        return {}
    return {"policy_kwargs": _RenamingUnpickler(io.BytesIO(raw)).load()}


def legacy_hyperparams(cfg: dict) -> dict:
    """The hyperparameters of a first-generation ``config.yml``, as loadable strings.

    A first-generation ``config.yml`` has ``algo`` at the top and callables stringified
    as ``<function ...>``/``<class ...>``.

    A stringified schedule becomes ``lin_X`` with ``X`` from the project's YAML for that
    algo (the only schedule the first generation wrote), and a stringified class in
    ``policy_kwargs`` becomes the import-path expression; both are checked against the
    model file when it loads (SB3 restores the policy from the zip itself).
    """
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
