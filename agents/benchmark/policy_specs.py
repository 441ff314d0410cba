"""What a ``--policies`` item of ``servo-evaluate`` names, and the policy it makes.

A registered tuner by its name (``agents.common.registry``; a shipped learned tuner's name
stands for its seeds, :func:`expand`), ``ALGO:PATH`` for a saved SB3 model,
``offline:FILE``, ``jax:FILE``, and ``NAME=POLICY`` / ``NAME=PATH`` to label any of them:
:func:`parse_spec` reads one into a :class:`Spec`, :func:`make_policy` makes its policy for
a vector env, :func:`uses_of` says what it uses when it runs (its track).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from agents.benchmark.report import base_name
from agents.common import registry
from agents.common.paths import PACKAGE_ROOT
from agents.common.registry import ALGOS, BASELINES

if TYPE_CHECKING:
    from agents.learning.jax_policy import JaxPolicy
    from agents.learning.offline import OfflinePolicy
    from agents.learning.rl import LearnedPolicy

SHIPPED = "agents/data/ppo/s1/model.zip"  # resolved from the package (``find_path``)
LABEL = re.compile(r"^[A-Za-z0-9_.+-]+$")


@dataclass
class Spec:
    """One ``--policies`` item: a baseline or a saved model, under its row label."""

    label: str
    kind: str  # a baseline's name, or "learned"
    algo: str | None = None
    path: Path | None = None
    policy: LearnedPolicy | OfflinePolicy | JaxPolicy | None = None  # loaded at the door
    env_kwargs: dict = field(default_factory=dict)

    def saved_path(self) -> Path:
        """The saved policy's path (a ``learned`` or ``offline`` spec's: ``parse_spec`` sets it)."""
        if self.path is None:
            raise ValueError(f"{self.label}: a {self.kind!r} policy without a path")
        return self.path


def uses_of(spec: Spec) -> str:
    """What ``spec``'s tuner uses when it runs (``registry.USES``): its track.

    A registered tuner's (or its seeds') is the registry's; a saved model that corrects a
    base tuner (a residual run) uses the model, any other saved model the observations.
    """
    for name in (spec.kind, base_name(spec.label)):
        if name in registry.names():
            return registry.spec(name).uses
    checked = getattr(spec.policy, "checked", None)  # a LearnedPolicy's run
    if spec.kind == "learned" and checked is not None and checked.info.resolved.residual:
        return "model"
    return "observations"


def find_path(text: str) -> Path:
    """``text`` from the working directory, else from the installed package.

    So the shipped policy's relative path works from anywhere; ``.zip`` may be left out.
    """
    p = Path(text)
    for cand in (p, PACKAGE_ROOT / p) if not p.is_absolute() else (p,):
        for c in (cand, cand.with_name(cand.name + ".zip")):
            if c.is_file():
                return c
        if cand.is_dir() and (cand / "model.zip").is_file():
            return cand / "model.zip"
    return p


def parse_spec(item: str) -> Spec:
    """``NAME=POLICY`` / ``POLICY`` as a :class:`Spec`; ``ValueError`` with the reason.

    POLICY is a baseline, ``ALGO:PATH``, ``offline:FILE``, ``jax:FILE`` or (named) ``PATH``.
    """
    label: str | None
    label, eq, rest = item.partition("=")
    if not eq:
        label, rest = None, item
    elif not LABEL.match(label):
        raise ValueError(f"{item!r}: label {label!r} may hold only letters, digits and _.+-")
    if rest in BASELINES:
        return Spec(label or rest, rest)
    algo, colon, path = rest.partition(":")
    if colon and algo in ("offline", "jax") and path:
        return Spec(label or algo, algo, None, find_path(path))
    if colon and algo in ALGOS and path:
        return Spec(label or algo, "learned", algo, find_path(path))
    if label and rest and not colon:
        return Spec(label, "learned", None, find_path(rest))
    raise ValueError(
        f"unknown policy {item!r}: use {', '.join(BASELINES)}, ALGO:PATH with "
        f"ALGO in {ALGOS}, offline:FILE (agents.learning.offline), jax:FILE "
        "(agents.learning.jax_ppo), or NAME=POLICY / NAME=PATH"
    )


def make_policy(spec, venv):
    """The policy object for a :class:`Spec` (or a spec string) on ``venv``.

    A baseline is made by the registry (``agents.common.registry.make``).
    """
    if isinstance(spec, str):
        spec = parse_spec(spec)
    if spec.kind in BASELINES:
        return registry.make(spec.kind, venv)
    if spec.kind == "offline":
        from agents.learning.offline import OfflinePolicy

        if spec.policy is None:
            spec.policy = OfflinePolicy.load(spec.path)
        return OfflinePolicy(spec.policy.saved, spec.path)  # a fresh frame stack per run
    if spec.kind == "jax":
        from agents.learning.jax_policy import JaxPolicy

        return JaxPolicy.load(spec.path)  # a fresh frame stack per run
    return learned_policy(spec)


def learned_policy(spec: Spec) -> LearnedPolicy:
    """A ``learned`` spec's saved model, loaded on first use (``RunError`` if it does not load)."""
    from agents.learning.rl import LearnedPolicy

    if spec.policy is None:
        spec.policy = LearnedPolicy.load(spec.path, spec.algo)
    if not isinstance(spec.policy, LearnedPolicy):
        raise TypeError(f"{spec.label}: holds {type(spec.policy).__name__}, not a learned policy")
    return spec.policy


def expand(item: str) -> list[str]:
    """A registered learned tuner's name as its shipped seeds, ``NAME.sK=ALGO:PATH``.

    Any other ``--policies`` item is returned as it is.
    """
    if item in registry.names(learned=True):
        s = registry.spec(item)
        return [f"{item}.s{k}={s.algo}:{path}" for k, path in enumerate(s.runs, 1)]
    return [item]
