"""``track-planner``: the clairvoyant planning bound of servo_env/ServoTracking-v0.

A yardstick, not a tuner, as ``zone-planner`` is for ServoTuning.  On an episode's
first step it copies each environment's exact state from the env's core into
:data:`BEAM` branches of a private core (``servo_env.envs.branching``) and plans the
whole episode there, in three stages.

Beams, each over a set of held tunings a step -- the grid ``agents.baselines.tracking.GRID``,
then the *open line*: the metering orifice at the top of its range and the relief valve
at :data:`RELIEF_LEVELS` evenly spaced settings of its range:

* each step, every branch previews every tuning over the coming interval
  (``TrackingCore.preview``: the env's reward on the true speed, the next interval's
  reference, load and oil known);
* branch 0 follows ``step-oracle``'s rule (its own best previewed tuning), and the
  other ``BEAM - 1`` branches are the ``(branch, tuning)`` pairs of highest return so
  far ``R_k + r_next`` among the rest; the branches are then gathered to their parents
  and stepped, and each ``R_k`` grows by the reward its step earned;
* at the horizon the branch of highest ``R`` is the beam's plan; per episode, the
  plan of the better beam is kept.

Refinement, step by step: each pass of :data:`REFINE` is a beam over the plan's own
set-points moved by ``-h``, 0 or ``+h`` (action units) on each axis, whose branch 0
follows the plan (so no pass lowers its return).

Refinement by segments, scored to the episode's end: each pass ``(L, h)`` of
:data:`SEGMENTS` cuts the episode into blocks of ``L`` steps and, block by block, tries
the plan with the block's set-points moved by ``(a, b)``, ``a, b`` in ``{-h, 0, h}``,
or held at the set-point before the block; each candidate runs the plan after the
block to the horizon, and the candidate of highest return
``R = R_before + R_block + R_after`` becomes the plan.  A beam's ranking by return so
far prunes a path that pays only later; this pass sees the whole return, and the
plan itself is one of its candidates, so it never lowers it either.

The tuner then replays the plan.  The branches are copies of the env's own episode,
its sensor noise's generator included, so a branch's ``R`` is the env's reward on the
measured speed and the replay earns exactly what was planned
(``tests/test_track_planner.py``); the first pass's branch 0 is ``step-oracle``'s own
episode, bit for bit, so the plan is never below it.  The benchmark reports every
episode on which a tuner of the new circuit beats it (a violation of the bound); the
conventional circuit is another plant, not a tuning, and is not bounded by it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.baselines.tracking import GRID, grid_actions
from servo_env.envs.branching import copy_envs, gather

# Branches per episode, and the refinement passes' offsets in action units (each pass
# halves them).  Measured on the test episodes (bench/bench_track_bound.py): more
# branches over the grid alone, or refinement from 0.1, left episodes on which a held
# tuning off the grid (settling-table's) beats the plan by up to 5.1; a first pass of
# 0.2 reaches it from the grid's neighbours.
BEAM = 4
REFINE = (0.2, 0.1, 0.05, 0.025)
# The grid's six relief settings were too coarse for the PPO tuners, which hold the
# orifice near fully open and move the relief valve finely: they beat the grid's plan
# on 5-11 of 240 episodes a setting.  The open line and the segments' whole-episode
# scoring are the two changes that measured (bench/bench_track_bound.py).
RELIEF_LEVELS = 11
SEGMENTS = ((50, 0.2), (25, 0.1), (12, 0.05))


def _moves(h: float) -> list[tuple[float, float]]:
    """A segment's moves: ``(0, 0)`` (the plan itself) first, then the other ``(a, b)``.

    ``a, b`` in ``{-h, 0, h}``: nine in all.
    """
    return [(0.0, 0.0)] + [(a, b) for a in (-h, 0.0, h) for b in (-h, 0.0, h) if a or b]


SEGMENT_CANDIDATES = len(_moves(1.0)) + 1  # a block's moves and its hold


class TrackPlanner:
    """A search over the whole episode from the true state: beams, then refinements.

    Module docstring.
    """

    def __init__(
        self,
        beam: int = BEAM,
        grid=GRID,
        refine=REFINE,
        steps: int | None = None,
        *,
        relief_levels: int = RELIEF_LEVELS,
        segments=SEGMENTS,
    ):
        if not isinstance(beam, int) or not 1 <= beam <= len(grid):
            raise ValueError(f"beam must be an integer in [1, {len(grid)}]; got {beam!r}")
        if any(not 0 < h <= 1 for h in refine):
            raise ValueError(f"refine offsets must be in (0, 1] (action units); got {refine!r}")
        if not isinstance(relief_levels, int) or relief_levels == 1 or relief_levels < 0:
            raise ValueError(
                f"relief_levels must be 0 (no open line) or an integer >= 2; got {relief_levels!r}"
            )
        for seg in segments:
            if len(seg) != 2 or not isinstance(seg[0], int) or seg[0] < 1 or not 0 < seg[1] <= 1:
                raise ValueError(
                    "segments must be (steps >= 1, offset in (0, 1]) pairs; "
                    f"got {tuple(segments)!r}"
                )
        self.beam = beam
        self.grid = np.asarray(grid, float)
        self.refine = tuple(float(h) for h in refine)
        self.relief_levels = relief_levels
        self.segments = tuple((int(L), float(h)) for L, h in segments)
        self.steps = steps
        self.core: Any = None  # the env's TrackingCore, once attached
        self.plan: np.ndarray | None = None
        self.planned: np.ndarray | None = None
        self.t = 0

    def attach(self, core) -> None:
        """The env's core, whose episodes the planner copies (``run_tuner`` calls this)."""
        self.core = core

    def reset(self, n: int) -> None:
        """New episodes: the next call plans them."""
        self.plan, self.planned, self.t = None, None, 0

    def __call__(self, interface, obs: np.ndarray, info: dict) -> np.ndarray:
        """The plan's action of this step (planned at the episode's first step)."""
        if self.core is None:
            raise RuntimeError("TrackPlanner needs the env's core: attach(env.core) first")
        if self.plan is None:
            steps = self.steps or int(self.core.max_steps or self.core.cfg.horizon)
            self.plan, self.planned = self.search(interface, steps)
        if self.t >= self.plan.shape[1]:
            raise RuntimeError(f"the plan holds {self.plan.shape[1]} steps; reset() first")
        u = self.plan[:, self.t]
        self.t += 1
        return u

    def search(self, interface, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The plan ``(n, steps, 2)`` (float32 actions) and its return ``(n,)``.

        The grid's beam and the open line's (per episode the better), then each pass
        of :data:`REFINE`: a beam over the plan's own action plus and minus ``h`` on
        each axis (nine candidates a step), whose branch 0 follows the plan, then each
        pass of :data:`SEGMENTS` (:meth:`_segments`); no pass lowers the return.
        """
        core, n = self.core, self.core.n
        tree = type(core)(n * self.beam, core.cfg, max_steps=core.max_steps)  # every pass's
        sets = [grid_actions(interface, self.grid)]
        if self.relief_levels:
            u1 = np.linspace(-1.0, 1.0, self.relief_levels)
            sets.append(np.stack([np.ones_like(u1), u1], axis=1))
        beams = [
            self._beam(tree, steps, lambda t, c=c: np.broadcast_to(c, (n, *c.shape)), None)
            for c in sets
        ]
        plan, value = beams[0]
        for p, v in beams[1:]:
            better = v > value
            plan, value = np.where(better[:, None, None], p, plan), np.maximum(v, value)
        for h in self.refine:
            offsets = np.array([(a, b) for a in (-h, 0.0, h) for b in (-h, 0.0, h)])
            here = plan.astype(float)

            def around(t, here=here, offsets=offsets):
                return np.clip(here[:, t, None, :] + offsets[None], -1.0, 1.0)

            plan, value = self._beam(tree, steps, around, len(offsets) // 2)
        if self.segments:
            base = type(core)(n, core.cfg, max_steps=core.max_steps)
            branches = type(core)(n * SEGMENT_CANDIDATES, core.cfg, max_steps=core.max_steps)
            for length, h in self.segments:
                plan, value = self._segments(base, branches, plan, steps, length, h)
        return plan, value

    def _segments(
        self, base, tree, plan, steps: int, length: int, h: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """One pass of blocks of ``length`` steps at offset ``h``, each scored to the horizon.

        ``base`` (``n`` envs) follows the plan from the env's state, block by block; at
        each block's start its state is copied into ``tree``'s ``n * c`` branches
        (:data:`SEGMENT_CANDIDATES`), candidate ``j`` of episode ``i`` (``j = 0``: the
        plan itself) runs to the horizon, and the best candidate's block enters the plan.
        """
        core, n = self.core, self.core.n
        moves = _moves(h)
        c = SEGMENT_CANDIDATES  # the moves, and the block held at the set-point before it
        copy_envs(base, np.arange(n), core, np.arange(n))
        plan = plan.copy()
        before = np.zeros(n)
        for s in range(0, steps, length):
            e = min(s + length, steps)
            cand = np.repeat(plan[:, None], c, axis=1)  # (n, c, steps, 2)
            block = cand[:, :, s:e]
            block[:, : len(moves)] = np.clip(
                block[:, : len(moves)] + np.asarray(moves, np.float32)[None, :, None], -1.0, 1.0
            )
            block[:, -1] = plan[:, max(s - 1, 0), None]
            copy_envs(tree, np.arange(n * c), base, np.repeat(np.arange(n), c))
            flat = cand.reshape(n * c, steps, 2)
            after = np.zeros(n * c)
            for t in range(s, steps):
                after += tree.step(flat[:, t])[1]
            plan = cand[np.arange(n), after.reshape(n, c).argmax(axis=1)]
            for t in range(s, e):
                before += base.step(plan[:, t])[1]
        return plan, before

    def _beam(self, tree, steps: int, candidates, lead) -> tuple[np.ndarray, np.ndarray]:
        """One beam pass from the env's state: ``candidates(t)`` ``(n, c, 2)`` actions a step.

        ``tree`` is the private core of ``n * beam`` branches, each first set to its
        episode's state in the env's core.  Branch 0 takes candidate ``lead`` (``None``:
        its best previewed one); the other branches are the best ``(branch, candidate)``
        pairs of the rest.
        """
        k, n = self.beam, self.core.n
        copy_envs(tree, np.arange(n * k), self.core, np.repeat(np.arange(n), k))
        ret = np.zeros((n, k))
        ret[:, 1:] = -np.inf  # the branches start as one
        hist = np.zeros((n * k, steps, 2), np.float32)
        rows = np.arange(n)[:, None]
        for t in range(steps):
            cands = candidates(t)
            c = cands.shape[1]
            scores = np.stack([tree.preview(np.repeat(cands[:, j], k, axis=0)) for j in range(c)])
            total = ret[:, :, None] + scores.T.reshape(n, k, c)
            first = total[:, 0].argmax(axis=1) if lead is None else np.full(n, lead)
            total[np.arange(n), 0, first] = -np.inf  # branch 0 takes it; the rest compete
            flat = total.reshape(n, k * c)
            best = np.argsort(-flat, axis=1, kind="stable")[:, : k - 1]
            parent = np.concatenate([np.zeros((n, 1), int), best // c], axis=1)
            choice = np.concatenate([first[:, None], best % c], axis=1)
            alive = np.concatenate([np.ones((n, 1), bool), np.isfinite(flat[rows, best])], axis=1)
            src = (rows * k + parent).ravel()
            gather(tree, src)
            hist = hist[src]
            u = cands[rows, choice].reshape(n * k, 2).astype(np.float32)
            hist[:, t] = u
            _, earned, _, _, _ = tree.step(u)
            ret = np.where(alive, ret[rows, parent] + earned.reshape(n, k), -np.inf)
        best = ret.argmax(axis=1)
        return hist[np.arange(n) * k + best], ret[np.arange(n), best]
