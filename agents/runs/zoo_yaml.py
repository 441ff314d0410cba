"""rl-zoo3's YAML dialect: safe loading plus the ``OrderedDict`` tag zoo writes."""

from __future__ import annotations

import json
from collections import OrderedDict
from pathlib import Path

import yaml


class _ZooLoader(yaml.SafeLoader):
    """Safe loading plus the one tag rl-zoo3 writes.

    Its ``config.yml``/``args.yml`` are ``yaml.dump`` of an ``OrderedDict``.  Nothing else
    is constructed.
    """


def _ordered_dict(loader, node):
    # ``!!python/object/apply:collections.OrderedDict`` holds [[[key, value], ...]]
    seq = loader.construct_sequence(node, deep=True)
    pairs = seq[0] if seq else []
    return OrderedDict((k, v) for k, v in pairs)


_ZooLoader.add_constructor(
    "tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict
)


def read_yaml(path) -> object:
    """The YAML file at ``path``, loaded safely plus rl-zoo3's ``OrderedDict`` tag."""
    return yaml.load(Path(path).read_text(), Loader=_ZooLoader)  # noqa: S506 (safe subclass)


def dump_yaml(data) -> str:
    """``data`` as safe YAML in key order, by way of JSON (tuples become lists)."""
    return yaml.safe_dump(json.loads(json.dumps(data)), sort_keys=False)
