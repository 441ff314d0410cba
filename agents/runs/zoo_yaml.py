"""rl-zoo3's YAML dialect: safe loading plus the ``OrderedDict`` tag zoo writes.

A run folder's YAML is data from elsewhere, so loading is bounded: at most
:data:`MAX_BYTES` of text and :data:`MAX_NODES` nodes once every alias is expanded
(a "billion laughs" file of 600 bytes expands to 10^9 nodes, and ``dump_yaml``, as any
consumer that walks the data, expands it).
"""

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
    if not isinstance(node, yaml.SequenceNode):
        raise _malformed(node, "its value is not a sequence")
    seq = loader.construct_sequence(node, deep=True)
    pairs = seq[0] if seq else []
    if len(seq) > 1 or not isinstance(pairs, list):
        raise _malformed(node, "it holds no single list of pairs")
    for pair in pairs:
        if not isinstance(pair, list) or len(pair) != 2:
            raise _malformed(node, f"{pair!r} is not a [key, value] pair"[:200])
        try:
            hash(pair[0])
        except TypeError:
            raise _malformed(node, f"the key {pair[0]!r} is not a scalar"[:200]) from None
    return OrderedDict((k, v) for k, v in pairs)


def _malformed(node, why: str) -> yaml.constructor.ConstructorError:
    return yaml.constructor.ConstructorError(
        None, None, f"a malformed OrderedDict tag: {why}", node.start_mark
    )


_ZooLoader.add_constructor(
    "tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict
)


MAX_BYTES = 1 << 20  # a run's config.yml is about 2 kB
MAX_NODES = 100_000  # after aliases are expanded


class YamlTooLargeError(yaml.YAMLError):
    """A YAML document beyond :data:`MAX_BYTES` or :data:`MAX_NODES`."""


def _expanded_size(node, memo: dict[int, int]) -> int:
    """Nodes of ``node`` with aliases expanded: ``1 + sum`` over its children, memoised."""
    key = id(node)
    if key in memo:
        return memo[key]
    memo[key] = MAX_NODES + 1  # a node that contains itself expands forever
    if isinstance(node, yaml.SequenceNode):
        size = 1 + sum(_expanded_size(c, memo) for c in node.value)
    elif isinstance(node, yaml.MappingNode):
        size = 1 + sum(_expanded_size(k, memo) + _expanded_size(v, memo) for k, v in node.value)
    else:
        size = 1
    memo[key] = size = min(size, MAX_NODES + 1)
    return size


def read_yaml(path) -> object:
    """The YAML file at ``path``, loaded safely plus rl-zoo3's ``OrderedDict`` tag.

    Raises :class:`YamlTooLargeError` (a ``yaml.YAMLError``) past the bounds above, and
    ``OSError`` if ``path`` is not a regular file (a FIFO or a device is never read).
    """
    path = Path(path)
    if not path.is_file():
        raise OSError(f"{path} is not a regular file")
    with open(path, "rb") as f:
        data = f.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise YamlTooLargeError(f"{path} is larger than {MAX_BYTES} bytes")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise yaml.YAMLError(f"{path} is not UTF-8 text ({e.reason} at byte {e.start})") from None
    loader = _ZooLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_size(node, {}) > MAX_NODES:
            raise YamlTooLargeError(
                f"{path} expands to more than {MAX_NODES} nodes (aliases nested in aliases)"
            )
        return loader.construct_document(node)
    except RecursionError:
        raise YamlTooLargeError(f"{path} is nested too deeply") from None
    finally:
        loader.dispose()


def dump_yaml(data) -> str:
    """``data`` as safe YAML in key order, by way of JSON (tuples become lists)."""
    return yaml.safe_dump(json.loads(json.dumps(data)), sort_keys=False)
