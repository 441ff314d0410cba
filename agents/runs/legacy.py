"""First-generation run folders of this project, and models saved before the re-layout.

A first-generation ``config.yml`` has ``algo`` at its top and callables stringified;
:func:`agents.runs.migrate.migrate_legacy` rewrites such a folder in the current format.
Models saved before 0.2 pickled their features extractor under its old module path
(``agents.features``). Loading does not rename modules: :func:`resave_renamed` (``python -m
agents.runs migrate RUN``) rewrites such a zip once, its ``policy_kwargs`` re-pickled under
the current modules and every other member, the weights among them, byte for byte.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import re
import zipfile
from pathlib import Path

from agents.common.paths import HYPERPARAMS
from agents.runs.hyperparams import MODEL_KEYS_WITH_SCHEDULES, read_hyperparams
from servo_env.common.fileio import atomic_write

# Modules renamed in 0.2 (the layered packages): old import path -> new.
MOVED_MODULES = {"agents.features": "agents.learning.features"}


class _RenamingUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        return super().find_class(MOVED_MODULES.get(module, module), name)


def moved_policy_kwargs(path) -> dict | None:
    """The ``policy_kwargs`` of a model zip that names a moved module, unpickled renamed.

    The modules are :data:`MOVED_MODULES`; ``None`` for any other zip.
    """
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    pk = data.get("policy_kwargs")
    if not isinstance(pk, dict) or ":serialized:" not in pk:
        return None
    raw = base64.b64decode(pk[":serialized:"].encode())
    if not any(old.encode() in raw for old in MOVED_MODULES):
        return None
    return _RenamingUnpickler(io.BytesIO(raw)).load()


def _renamed_data(data: bytes, policy_kwargs: dict) -> bytes:
    """The zip's ``data`` JSON with ``policy_kwargs`` pickled under the current modules."""
    import cloudpickle

    doc = json.loads(data)
    pk = dict(doc["policy_kwargs"])
    pk[":serialized:"] = base64.b64encode(cloudpickle.dumps(policy_kwargs)).decode()
    for key, value in pk.items():
        if isinstance(value, str) and key != ":serialized:":
            for old, new in MOVED_MODULES.items():
                value = value.replace(f"'{old}.", f"'{new}.")
            pk[key] = value
    doc["policy_kwargs"] = pk
    return json.dumps(doc, indent=4).encode()


def copy_renamed(src, dst) -> bool:
    """Copy the SB3 zip ``src`` to ``dst``; whether its ``policy_kwargs`` were re-pickled.

    They are if they name a moved module; every other member is copied as it is.
    """
    renamed = moved_policy_kwargs(src)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for member in zin.infolist():
            data = zin.read(member)
            if member.filename == "data" and renamed is not None:
                data = _renamed_data(data, renamed)
            zout.writestr(member, data)
    return renamed is not None


def resave_renamed(path) -> bool:
    """Rewrite the model zip ``path`` in place (atomically) if it names a moved module.

    Whether it did; the weights and every member but ``data`` are unchanged.
    """
    path = Path(path)
    if moved_policy_kwargs(path) is None:
        return False
    with atomic_write(path) as tmp:
        copy_renamed(path, tmp)
    return True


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
