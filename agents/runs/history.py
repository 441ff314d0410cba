"""A run's validation history, ``evaluations.npz``, and what a resume carries of it.

``evaluations.npz`` holds one row per validation: ``timesteps`` ``(k,)``, and per
episode ``results`` (returns), ``ep_lengths`` and each domain metric, ``(k, episodes)``;
the keys of SB3's ``EvalCallback`` plus ours.  A resume from a model at ``N`` steps
continues the rows with ``timesteps <= N`` (later ones belong to a future the resumed
run no longer has), and its best so far is the best mean return among them.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.runs.errors import RunError
from agents.runs.model_set import Checked, ModelSet, check_set, model_set
from servo_env.common.fileio import atomic_write

HISTORY_FILE = "evaluations.npz"


def empty_history(metrics) -> dict[str, list]:
    """A history with no validation yet: ``timesteps``, ``results``, ``ep_lengths``, metrics."""
    return {"timesteps": [], "results": [], "ep_lengths": [], **{k: [] for k in metrics}}


def read_history(run, metrics, *, upto: int | None = None) -> dict[str, list]:
    """The validations of ``run/evaluations.npz`` as lists, those at ``<= upto`` steps.

    An absent file is an empty history; a metric the file lacks (written by an older
    version) is NaN for its rows.  :class:`RunError` naming the file if it is unreadable
    or its arrays disagree in length.
    """
    path = Path(run) / HISTORY_FILE
    hist = empty_history(metrics)
    if not path.is_file():
        return hist
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise RunError(f"{path} is not a readable history ({type(e).__name__}: {e})") from None
    if "timesteps" not in arrays or "results" not in arrays:
        raise RunError(f"{path} has no timesteps or results")
    ts = arrays["timesteps"].reshape(-1)
    k = len(ts)
    keep = np.ones(k, dtype=bool) if upto is None else ts <= upto
    for key in hist:
        a = arrays.get(key)
        if a is None:
            width = arrays["results"].shape[1] if arrays["results"].ndim == 2 else 0
            a = np.full((k, width), np.nan)
        if len(a) != k:
            raise RunError(f"{path}: {key} has {len(a)} rows, timesteps {k}")
        hist[key] = a[keep].tolist()
    return hist


def write_history(run, hist: dict[str, list]) -> None:
    """Write ``hist`` as ``run/evaluations.npz``, atomically."""
    with atomic_write(Path(run) / HISTORY_FILE) as tmp:
        # allow_pickle=True is numpy's default, named so that no array binds to it
        np.savez(tmp, allow_pickle=True, **{k: np.asarray(v) for k, v in hist.items()})


def best_mean_return(hist: dict[str, list]) -> float:
    """The best mean return over the history's validations (``-inf`` if there is none)."""
    means = [float(np.mean(r)) for r in hist["results"] if len(r)]
    return max(means, default=-np.inf)


@dataclass
class Carried:
    """What a resume takes along: the history so far and, into a new folder, the best set."""

    history: dict[str, list]
    bar: float  # the mean return a new best must beat
    best: ModelSet | None  # to copy into the new run folder's best/


def carry(checked: Checked, out, metrics) -> Carried:
    """The history a resume of ``checked`` into the run folder ``out`` continues.

    The validations up to the resumed model's steps.  Resumed in place, the run's own
    ``best/`` stays and its return is the bar a new best must pass.  Into a new folder,
    the source's ``best/`` is carried along if it is complete and no newer than the
    resumed model; otherwise the history comes without a bar (``-inf``), since the model
    that set it is not part of the new run's past.
    """
    src, done = checked.ms.run, checked.timesteps
    hist = read_history(src, metrics, upto=done)
    if Path(out).resolve() == src.resolve():
        return Carried(hist, best_mean_return(hist), None)
    best = model_set(src / "best" / "best_model.zip")
    try:
        ok = best.exists and check_set(best, need_replay_buffer=False).timesteps <= done
    except RunError:
        ok = False
    if ok:
        return Carried(hist, best_mean_return(hist), best)
    return Carried(hist, -np.inf, None)
