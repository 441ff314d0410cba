"""rl-zoo3's Python-expression strings, parsed by a grammar instead of ``eval``.

rl-zoo3 writes ``policy_kwargs`` and ``normalize`` as Python source and ``eval``s them.
A run folder is shared as data, so here the string is parsed with :mod:`ast` and only
this grammar is built into objects:

* literals: numbers (with a sign), strings, ``True``/``False``/``None``, lists, tuples and
  ``{...}`` dicts of them;
* ``dict(key=value, ...)``: keyword arguments only;
* a class, by one of two spellings, and only where ``classes`` allows it:

  - an attribute path in rl-zoo3's names ``nn`` (``torch.nn``) and ``th`` (``torch``),
    e.g. ``nn.ReLU``, ``th.nn.Tanh``, ``th.optim.Adam``;
  - ``importlib.import_module('MODULE').NAME`` with ``MODULE`` one of
    :data:`IMPORTABLE` (the way this project names its feature extractors).

  The object reached must be a class deriving from ``torch.nn.Module`` or
  ``torch.optim.Optimizer``: an activation, a network, an extractor or an optimiser.

Anything else (another call, a name, a subscript, an operator, a lambda, a comprehension)
is refused with a :class:`~agents.runs.errors.RunError` naming the key and the construct,
before any of it runs.  Torch is imported only if the string names a class.
"""

from __future__ import annotations

import ast
import importlib
from typing import Any

from agents.runs.errors import RunError

# Modules whose classes ``importlib.import_module(...)`` may reach: ours and SB3's layers.
IMPORTABLE = (
    "agents.learning.features",
    "stable_baselines3.common.torch_layers",
    "sb3_contrib.common.torch_layers",
    "torch.nn",
)
# rl-zoo3's root names (``rl_zoo3.exp_manager`` imports ``torch as th`` and ``torch.nn as nn``).
ROOTS = {"nn": "torch.nn", "th": "torch"}
MAX_LENGTH = 10_000  # characters; rl-zoo3's longest shipped string has about 300
MAX_DEPTH = 20  # nesting of the parsed tree


def _allowed_class(obj: Any) -> bool:
    import torch

    return isinstance(obj, type) and issubclass(obj, torch.nn.Module | torch.optim.Optimizer)


class _Builder:
    def __init__(self, key: str, source: str, classes: bool):
        self.key, self.source, self.classes = key, source, classes

    def refuse(self, node: ast.AST, why: str) -> RunError:
        snippet = ast.get_source_segment(self.source, node) or type(node).__name__
        return RunError(f"{self.key} {self.source!r}: {why}: {snippet!r}")

    def build(self, node: ast.AST, depth: int = 0) -> Any:
        if depth > MAX_DEPTH:
            raise self.refuse(node, f"nested deeper than {MAX_DEPTH}")
        d = depth + 1
        if isinstance(node, ast.Constant):
            if node.value is Ellipsis or isinstance(node.value, bytes | complex):
                raise self.refuse(node, "not a number, string, bool or None")
            return node.value
        if (
            isinstance(node, ast.UnaryOp)
            and isinstance(node.op, ast.USub | ast.UAdd)
            and isinstance(node.operand, ast.Constant)
            and isinstance(node.operand.value, int | float)
            and not isinstance(node.operand.value, bool)
        ):
            v = node.operand.value
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.List):
            return [self.build(e, d) for e in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(self.build(e, d) for e in node.elts)
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise self.refuse(node, "** unpacking is not allowed")
            keys = [self.build(k, d) for k in node.keys if k is not None]
            if not all(isinstance(k, str | int | float) for k in keys):
                raise self.refuse(node, "dict keys must be strings or numbers")
            return dict(zip(keys, (self.build(v, d) for v in node.values), strict=True))
        if isinstance(node, ast.Call):
            return self.call(node, d)
        if isinstance(node, ast.Attribute):
            return self.attribute(node)
        if isinstance(node, ast.Name):
            raise self.refuse(node, "a bare name is not allowed (only dict(...), nn.X, th.X)")
        raise self.refuse(node, f"{type(node).__name__} is not allowed")

    def call(self, node: ast.Call, depth: int) -> Any:
        f = node.func
        if isinstance(f, ast.Name) and f.id == "dict":
            if node.args:
                raise self.refuse(node, "dict(...) takes keyword arguments only")
            if any(k.arg is None for k in node.keywords):
                raise self.refuse(node, "** unpacking is not allowed")
            return {k.arg: self.build(k.value, depth) for k in node.keywords}
        raise self.refuse(node, "the only call allowed is dict(...)")

    def attribute(self, node: ast.Attribute) -> Any:
        if not self.classes:
            raise self.refuse(node, "no class may be named here")
        names: list[str] = []
        base: ast.AST = node
        while isinstance(base, ast.Attribute):
            names.append(base.attr)
            base = base.value
        names.reverse()
        if isinstance(base, ast.Name) and base.id in ROOTS:
            module = ROOTS[base.id]
        elif (
            isinstance(base, ast.Call)
            and isinstance(base.func, ast.Attribute)
            and isinstance(base.func.value, ast.Name)
            and base.func.value.id == "importlib"
            and base.func.attr == "import_module"
            and len(base.args) == 1
            and not base.keywords
            and isinstance(base.args[0], ast.Constant)
            and isinstance(base.args[0].value, str)
        ):
            module = base.args[0].value
            if module not in IMPORTABLE:
                raise self.refuse(
                    node, f"importlib.import_module may reach only {', '.join(IMPORTABLE)}"
                )
        else:
            raise self.refuse(node, "a class must be nn.X, th.X or importlib.import_module(...).X")
        if any(n.startswith("_") for n in names):
            raise self.refuse(node, "private attributes are not allowed")
        try:
            obj: Any = importlib.import_module(module)
            for n in names:
                obj = getattr(obj, n)
        except (ImportError, AttributeError) as e:
            raise self.refuse(node, f"cannot be found ({e})") from None
        if not _allowed_class(obj):
            raise self.refuse(
                node, "not a torch.nn.Module or torch.optim.Optimizer class"
            ) from None
        return obj


def parse_expression(source: str, key: str, *, classes: bool = True) -> Any:
    """The object an rl-zoo3 expression string stands for, by the grammar above.

    ``key`` names the hyperparameter in errors; ``classes=False`` refuses class names too
    (``normalize`` holds only literals).  Raises :class:`RunError`, never runs the string.
    """
    if not isinstance(source, str):
        raise RunError(f"{key} must be a string; got {type(source).__name__}")
    if len(source) > MAX_LENGTH:
        raise RunError(f"{key}: {len(source)} characters, more than {MAX_LENGTH}")
    try:
        tree = ast.parse(source.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as e:
        raise RunError(f"{key} {source!r} is not an expression ({type(e).__name__})") from None
    return _Builder(key, source.strip(), classes).build(tree.body)
