"""A learned tuner's seeds side by side in one env batch of the benchmark.

``servo-evaluate`` runs the seeds ``NAME.s1`` .. ``NAME.sK`` of a tuner whose runs share
their wrappers and keep no ``VecNormalize`` statistics of their own (the residual tuners)
in one env batch of ``K x episodes`` envs (:func:`seed_groups`, :class:`SeedBatch`): the
residual base then plans every seed's envs in one call, and each seed's records are
those of its own run.
"""

from __future__ import annotations

import json
from typing import Any, Protocol

import numpy as np

from agents.benchmark.report import SEED


class Spec(Protocol):
    """What grouping reads of ``agents.benchmark.policy_specs.Spec`` (no import: no cycle)."""

    label: str
    kind: str
    policy: Any
    env_kwargs: dict


class SeedBatch:
    """The seeds of one learned tuner side by side in one env batch, each on its block.

    Env ``j * episodes + i`` runs episode ``i`` under seed ``j``'s policy.  The seeds share
    the run's wrappers, which batch over envs (the frame stack and the residual base, so
    that ``zone-mpc`` plans every seed's envs in one call); each seed's policy acts on its
    own block of observations.  Only for seeds without ``VecNormalize`` statistics of
    their own (:func:`seed_groups`).
    """

    def __init__(self, policies: list, episodes: int):
        self.policies, self.episodes = policies, episodes

    def wrap(self, venv):
        """``venv`` in the seeds' common wrappers (the first seed's: they are the same)."""
        return self.policies[0].wrap(venv)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """Each seed's actions on its block of ``obs``, stacked; no recurrent state."""
        n = self.episodes
        acts = [
            p.predict(obs[j * n : (j + 1) * n], deterministic=deterministic)[0]
            for j, p in enumerate(self.policies)
        ]
        return np.concatenate(acts), None


def _batch_key(sp: Spec):
    """What seeds must share to run in one :class:`SeedBatch`, or None if ``sp`` cannot."""
    from agents.learning.rl import LearnedPolicy

    m = SEED.match(sp.label)
    pol = sp.policy
    if m is None or sp.kind != "learned" or not isinstance(pol, LearnedPolicy):
        return None
    if pol.recurrent or pol.checked.vecnormalize is not None:
        return None
    resolved = pol.checked.info.resolved
    return (m["base"], json.dumps(sp.env_kwargs, sort_keys=True), pol.frame_stack,
            json.dumps(resolved.residual, sort_keys=True))  # fmt: skip


def seed_groups(specs: list[Spec]) -> list[list[Spec]]:
    """``specs`` in order, grouped: the consecutive seeds of one batchable tuner together.

    Seeds group when their ``_batch_key`` is the same; every other spec stands alone.
    """
    groups: list[list[Spec]] = []
    last = None
    for sp in specs:
        key = _batch_key(sp)
        if key is not None and key == last:
            groups[-1].append(sp)
        else:
            groups.append([sp])
        last = key
    return groups
