"""Tuners of servo_env/ServoTracking-v0 that need no learning.

* ``fixed``: the thesis's five turns at 100 psi (``x0`` 0.379, ``p_r`` 0.1), held.
* ``settling-table``: the settling-time optimiser's tuning at the nominal condition
  (``analysis.settling.optimise`` at the rig's load and the env's ``eps``), held: the
  thesis's method, a table computed off line, carried to the closed loop.
* ``step-oracle``: clairvoyant one step ahead: each step, every tuning of :data:`GRID`
  is simulated over the coming interval from the true state (``TrackingCore.preview``)
  and the one of best reward on the true speed is applied.  It knows the next
  interval's reference, load and oil: a yardstick, not a tuner; being greedy it is no
  upper bound either, but every reward it earns is a real step of the env.
* ``best-fixed``: the held tuning of the grid :data:`GRID` with the highest mean
  return on the validation episodes (``agents.common.tracking_episodes``): a constant
  tuned for the task itself, the strongest tuner here that reads nothing.

Each is registered under its name in ``agents.common.registry``.

The conventional circuit in the same loop is the env with ``circuit="conventional"``
(``agents.benchmark.tracking``).  Each tuner maps ``(obs, info)`` of a batch to
actions through the env's one action map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.common.tracking_episodes import VAL_SEED0, run_tuner
from servo_env.analysis.settling import optimise

NOMINAL = (0.379, 0.1)
# Held tunings searched by best-fixed (and the benchmark's hindsight yardstick): the
# action map's x0 range 0.05-1.5 (5 turns is 0.379) and relief settings up to 0.3,
# above which every tuning of the validation episodes tracks worse.
GRID_X0 = (0.2, 0.379, 0.6, 0.8, 1.0, 1.25, 1.5)
GRID_P_R = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3)
GRID = tuple((x, p) for x in GRID_X0 for p in GRID_P_R)


@dataclass
class HeldTuning:
    """One tuning ``(x0, p_r)`` held every step: scalars (all envs) or one per env."""

    x0: float | np.ndarray
    p_r: float | np.ndarray

    def __call__(self, interface, obs: np.ndarray, info: dict) -> np.ndarray:
        """The held tuning's action, for each row of ``obs``."""
        u = np.asarray(interface.actions.action(self.x0, self.p_r), np.float32)
        return np.broadcast_to(u.reshape(-1, 2), (len(obs), 2)).copy()


def grid_actions(interface, grid=GRID) -> np.ndarray:
    """The actions ``(cells, 2)`` that set ``grid``'s tunings, through the env's action map."""
    x0, p_r = np.asarray(grid, float).T
    return np.asarray(interface.actions.action(x0, p_r), float).reshape(-1, 2)


def previewed_rewards(core, cands: np.ndarray) -> np.ndarray:
    """``(n, cells)``: each env's next-step reward under each candidate action of ``cands``.

    ``TrackingCore.preview`` of candidate ``j`` sent to all ``n`` envs, from the true
    state; the core is left as it was.
    """
    n = core.n
    return np.stack([core.preview(np.broadcast_to(c, (n, 2))) for c in cands], axis=1)


def nominal_tuning() -> HeldTuning:
    """``fixed``: the thesis's five turns at 100 psi, :data:`NOMINAL`, held."""
    return HeldTuning(*NOMINAL)


def grid_records(seeds, env_kwargs: dict, grid=GRID) -> dict[str, np.ndarray]:
    """``run_tuner``'s record of every held tuning of ``grid`` on ``seeds``, ``(cells, episodes)``.

    One batch: env ``c * len(seeds) + e`` holds tuning ``c`` on episode ``e`` (the
    batch changes no bit of an episode's record).
    """
    seeds = list(seeds)
    x0, p_r = (np.repeat(np.asarray(g, float), len(seeds)) for g in zip(*grid, strict=True))
    rec = run_tuner(HeldTuning(x0, p_r), seeds * len(grid), env_kwargs)
    return {k: v.reshape(len(grid), len(seeds)) for k, v in rec.items()}


def grid_returns(seeds, env_kwargs: dict, grid=GRID) -> np.ndarray:
    """Returns ``(len(grid), len(seeds))`` of every held tuning of ``grid`` on ``seeds``."""
    return grid_records(seeds, env_kwargs, grid)["return"]


def best_fixed_scored(env_kwargs: dict, episodes: int = 16) -> tuple[HeldTuning, float]:
    """:func:`best_fixed` and its mean return on those validation episodes."""
    mean = grid_returns(range(VAL_SEED0, VAL_SEED0 + episodes), env_kwargs).mean(axis=1)
    best = int(mean.argmax())
    return HeldTuning(*GRID[best]), float(mean[best])


def best_fixed(env_kwargs: dict, episodes: int = 16) -> HeldTuning:
    """The grid's held tuning of highest mean return on ``episodes`` validation episodes."""
    return best_fixed_scored(env_kwargs, episodes)[0]


def settling_table(eps: float) -> HeldTuning:
    """The optimiser's tuning at the rig's load (module docstring)."""
    opt = optimise(0.058, eps)["optimum"]
    if opt is None:
        raise RuntimeError(f"the settling optimiser found no feasible tuning at eps {eps:g}")
    return HeldTuning(opt["x0"], opt["p_r"])


class StepOracle:
    """Greedy clairvoyant: the grid tuning of best next-step reward (module docstring)."""

    def __init__(self, grid=GRID):
        self.grid = np.asarray(grid, float)
        self.core = None

    def attach(self, core) -> None:
        """The env's core, whose :meth:`preview` the oracle asks (``run_tuner`` calls this)."""
        self.core = core

    def __call__(self, interface, obs: np.ndarray, info: dict) -> np.ndarray:
        """Each environment's action: the candidate whose previewed reward is highest."""
        if self.core is None:
            raise RuntimeError("StepOracle needs the env's core: attach(env.core) first")
        cands = grid_actions(interface, self.grid)
        return cands[previewed_rewards(self.core, cands).argmax(axis=1)].astype(np.float32)
