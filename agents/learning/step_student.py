"""``step-student``: ``step-oracle`` learned, a ServoTracking-v0 tuner that reads the observations.

``step-oracle`` (``agents.baselines.tracking``) simulates each tuning ``u_j`` of the grid
:data:`~agents.baselines.tracking.GRID` over the coming interval from the env's true
state and applies the best.  It knows what no rig's computer knows: the true state,
the valves' true calibration under a plant spread, the next interval's reference and
load.  A student learns the same choice from the observations alone: a network
:class:`GridScorer` maps the last ``frames`` observations ``o_{t-k+1..t}`` to a score
per grid tuning,

    s_j(o) ~ r_j(x_t) - mean_i r_i(x_t),

the next interval's reward ``r_j`` of tuning ``j`` from the true state ``x_t``
(``TrackingCore.preview``), centred over the grid (only the differences choose), and
:class:`StepStudent` sends ``u_{argmax_j s_j}``.  Regressed on every tuning at every
state, the scores are the expected reward given what is observed, so the greedy choice
is the best one step ahead that the observations allow, the spread's valves included:
the observations carry how the plant answers.  The labels need the simulator
(training only, ``agents.learning.step_dagger``); the tuner runs on the observations.

The frame stack holds the last ``frames`` observations, newest last; a new episode's
first observation fills it (every frame is a real observation of the episode, as the
step is given the episode's own warm-up interval).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from agents.baselines.tracking import GRID, grid_actions

WEIGHTS = "model.npz"  # arrays only: loading unpickles nothing
SPEC = "model.json"


class FrameStack:
    """The last ``frames`` observations of ``n`` envs, ``(n, frames * d)``, newest last."""

    def __init__(self, frames: int):
        if not isinstance(frames, int) or not 1 <= frames <= 64:
            raise ValueError(f"frames must be an integer in [1, 64]; got {frames!r}")
        self.frames = frames
        self.buf: np.ndarray | None = None

    def push(self, obs: np.ndarray, starts: np.ndarray | None = None) -> np.ndarray:
        """Add ``obs`` ``(n, d)``; the envs ``starts`` (all, for a new batch) restart full of it."""
        obs = np.asarray(obs, np.float32)
        if self.buf is None or self.buf.shape[0] != len(obs) or starts is None:
            self.buf = np.repeat(obs[:, None], self.frames, axis=1)
        else:
            self.buf = np.concatenate([self.buf[:, 1:], obs[:, None]], axis=1)
            self.buf[starts] = obs[starts][:, None]
        return self.buf.reshape(len(obs), -1).copy()


class GridScorer(torch.nn.Module):
    """Scores ``(b, cells)`` of the grid's tunings from stacked observations ``(b, inputs)``.

    ``(x - mean) / std`` (the training data's, fixed buffers), then ``layers`` ReLU
    layers of ``width``, then one linear output per grid cell.
    """

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, inputs: int, cells: int, width: int = 512, layers: int = 2):
        super().__init__()
        self.config = {"inputs": int(inputs), "cells": int(cells), "width": int(width)}
        self.config["layers"] = int(layers)
        self.register_buffer("mean", torch.zeros(inputs))
        self.register_buffer("std", torch.ones(inputs))
        mods: list[torch.nn.Module] = []
        n = inputs
        for _ in range(layers):
            mods += [torch.nn.Linear(n, width), torch.nn.ReLU()]
            n = width
        mods.append(torch.nn.Linear(n, cells))
        self.net = torch.nn.Sequential(*mods)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The scores of every cell."""
        return self.net((x - self.mean) / self.std)

    def set_scaling(self, x: np.ndarray) -> None:
        """The input scaling from samples ``x`` ``(N, inputs)``: their mean and std (floor 1e-3)."""
        self.mean.copy_(torch.as_tensor(x.mean(axis=0), dtype=torch.float32))
        self.std.copy_(torch.as_tensor(x.std(axis=0) + 1e-3, dtype=torch.float32))


class StepStudent:
    """The tuner: each step the grid tuning the scorer ranks first (module docstring).

    A tuner of ``agents.common.tracking_episodes.run_tuner``: ``reset(n)`` as episodes
    start, then ``(interface, obs, info) -> actions`` ``(n, 2)`` each step.
    """

    def __init__(self, scorer: GridScorer, frames: int, grid=GRID):
        self.grid = np.asarray(grid, float)
        if scorer.config["cells"] != len(self.grid):
            raise ValueError(
                f"the scorer has {scorer.config['cells']} outputs, the grid {len(self.grid)} cells"
            )
        self.scorer = scorer.eval()
        self.frames = frames
        self.stack = FrameStack(frames)

    def reset(self, n: int) -> None:
        """``n`` episodes start: the frame stack restarts with their first observations."""
        self.stack = FrameStack(self.frames)

    def scores(self, x: np.ndarray) -> np.ndarray:
        """The scorer's ``(n, cells)`` on stacked observations ``x``."""
        with torch.no_grad():
            return self.scorer(torch.as_tensor(x, dtype=torch.float32)).numpy()

    def choose(self, x: np.ndarray) -> np.ndarray:
        """The cell of highest score per row of ``x``, ``(n,)``."""
        return self.scores(x).argmax(axis=1)

    def __call__(self, interface, obs: np.ndarray, info: dict) -> np.ndarray:
        """The actions of the chosen cells, through the env's action map."""
        x = self.stack.push(obs, np.zeros(len(obs), bool))  # a new stack fills with obs
        return grid_actions(interface, self.grid)[self.choose(x)].astype(np.float32)

    def save(self, folder: Path) -> Path:
        """``folder/model.npz`` (the scorer's tensors) and ``model.json`` (its shape); the npz."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        arrays = {k: v.numpy() for k, v in self.scorer.state_dict().items()}
        np.savez(folder / WEIGHTS, grid=self.grid, **arrays)
        spec = {**self.scorer.config, "frames": self.frames}
        (folder / SPEC).write_text(json.dumps(spec, indent=1) + "\n")
        return folder / WEIGHTS

    @classmethod
    def load(cls, path) -> StepStudent:
        """The tuner of a run folder, or of its ``model.npz``; ``ValueError`` if it is not one."""
        path = Path(path)
        folder = path if path.is_dir() else path.parent
        if not (folder / WEIGHTS).is_file() or not (folder / SPEC).is_file():
            raise ValueError(f"{folder}: no {WEIGHTS} and {SPEC} of a step-student run")
        spec = json.loads((folder / SPEC).read_text())
        frames = spec.pop("frames")
        scorer = GridScorer(**spec)
        with np.load(folder / WEIGHTS, allow_pickle=False) as z:
            grid = z["grid"]
            state = {k: torch.as_tensor(z[k]) for k in z.files if k != "grid"}
        scorer.load_state_dict(state)
        return cls(scorer, frames, grid)
