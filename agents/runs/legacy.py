"""First-generation run folders of this project, and modules renamed since.

A first-generation ``config.yml`` has ``algo`` at its top and callables stringified;
:func:`agents.runs.migrate.migrate_legacy` rewrites such a folder in the current format.
Models saved before 0.2 pickled their features extractor under its old module path
(``agents.features``); no reader unpickles a zip's entries any more
(``agents.runs.model_zip``), so they load as any other, and only ``migrate --trust``,
comparing a zip's pickled policy with ``config.yml``, reads them, through
:class:`RenamingUnpickler`.
"""

from __future__ import annotations

import pickle
import re

from agents.common.paths import HYPERPARAMS
from agents.runs.hyperparams import MODEL_KEYS_WITH_SCHEDULES, read_hyperparams

# Modules renamed in 0.2 (the layered packages): old import path -> new.
MOVED_MODULES = {"agents.features": "agents.learning.features"}


class RenamingUnpickler(pickle.Unpickler):
    """An unpickler that finds :data:`MOVED_MODULES` under their new paths.

    Only ``migrate --trust`` uses it, on a folder its owner vouched for.
    """

    def find_class(self, module, name):
        """The class ``name`` of ``module``, the module renamed if it moved."""
        return super().find_class(MOVED_MODULES.get(module, module), name)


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
