"""SB3 callbacks of ``servo-train``: domain metrics, evaluation, atomic saving, signals.

* :class:`DomainMetricsCallback` -- at each rollout's end, ``rollout/<metric>`` for
  ``agents.common.metrics.DOMAIN_METRICS``, averaged over ``model.ep_info_buffer`` (the last 100
  episodes, as SB3's own ``rollout/ep_rew_mean``).
* :class:`ServoEvalCallback` -- SB3's ``EvalCallback`` that also logs ``eval/<metric>``,
  prints each evaluation (step, mean return, time in zone) as it comes, writes
  ``evaluations.npz`` atomically, and saves the best model *with* its statistics.
* :class:`AtomicCheckpointCallback` -- SB3's ``CheckpointCallback`` names, written through
  ``agents.runs.model_set.save_model_set`` (companions first, the zip last, each atomic).
* :class:`StopOnSignal` and :class:`ProgressPrinter` -- a SIGINT/SIGTERM ends ``learn`` at
  the next step so that the caller saves a consistent model; periodic progress lines when
  the progress bar is off.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

from agents.common.metrics import DOMAIN_METRICS
from agents.runs import model_set
from agents.runs.history import best_mean_return, empty_history, write_history


def _means(episodes) -> dict:
    """Means over episodes of the per-episode metrics: the benchmark table's statistic."""
    out = {}
    for k in DOMAIN_METRICS:
        vals = [e[k] for e in episodes if k in e]
        if vals:
            out[k] = float(np.mean(vals))
    return out


class DomainMetricsCallback(BaseCallback):
    """``rollout/<metric>``: means over the episodes SB3 keeps for ``rollout/ep_rew_mean``."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        for k, v in _means(self.model.ep_info_buffer or []).items():
            self.logger.record(f"rollout/{k}", v)


class SaveBestCallback(BaseCallback):
    """Called by :class:`ServoEvalCallback` on a new best: the model set ``best/``."""

    def __init__(self, folder: Path, replay_buffer: bool):
        super().__init__()
        self.folder = Path(folder)
        self.replay_buffer = replay_buffer

    def _on_step(self) -> bool:
        ms = model_set.model_set(self.folder / "best_model.zip")
        model_set.save_model_set(self.model, ms, replay_buffer=self.replay_buffer)
        return True


class ServoEvalCallback(EvalCallback):
    """``EvalCallback`` with domain metrics, printed results and atomic files.

    ``best_model_save_path`` and ``log_path`` of the parent are left unset: it saves the
    best model without its VecNormalize statistics (so a resume from ``best/`` would
    restart them) and writes ``evaluations.npz`` in place; this class does both itself.
    """

    def __init__(
        self,
        eval_env,
        *,
        run: Path,
        replay_buffer: bool,
        printer=print,
        history: dict[str, list] | None = None,
        best_mean_reward: float | None = None,
        **kw,
    ):
        self.run = Path(run)
        super().__init__(
            eval_env,
            callback_on_new_best=SaveBestCallback(self.run / "best", replay_buffer),
            log_path=None,
            best_model_save_path=None,
            **kw,
        )
        self.printer = printer
        self._episodes: list[dict] = []
        # A resumed run continues its history, and a new best must beat the old one.
        self.history = history if history is not None else empty_history(DOMAIN_METRICS)
        self.best_mean_reward = (
            best_mean_return(self.history) if best_mean_reward is None else best_mean_reward
        )

    def _log_success_callback(self, locals_, globals_) -> None:
        super()._log_success_callback(locals_, globals_)
        info = locals_["info"]
        if locals_["done"] and "episode" in info:
            self._episodes.append(info["episode"])
            # evaluate_policy returns straight into the parent's logger.dump: recording the
            # running means here is the last chance to get them into the same dump.
            for k, v in _means(self._episodes).items():
                self.logger.record(f"eval/{k}", v)

    def _on_step(self) -> bool:
        due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if due:
            self._episodes = []
        cont = super()._on_step()
        if due:
            eps = self._episodes
            rets = [e["r"] for e in eps]
            m = _means(eps)
            h = self.history
            h["timesteps"].append(self.num_timesteps)
            h["results"].append(rets)
            h["ep_lengths"].append([e["l"] for e in eps])
            for k in DOMAIN_METRICS:
                h[k].append([e.get(k, np.nan) for e in eps])
            write_history(self.run, h)
            best = " (new best)" if self.last_mean_reward >= self.best_mean_reward else ""
            self.printer(
                f"eval at {self.num_timesteps} steps: mean return "
                f"{np.mean(rets):.2f} +- {np.std(rets):.2f} over {len(rets)} episodes, "
                f"time in zone {m.get('time_in_zone_pct', float('nan')):.1f} %, "
                f"zone margin {m.get('zone_margin_db', float('nan')):.3f} dB{best}"
            )
        return cont


class AtomicCheckpointCallback(CheckpointCallback):
    """``CheckpointCallback`` whose model, statistics and replay buffer are one atomic set."""

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            ms = model_set.model_set(self._checkpoint_path(extension="zip"))
            model_set.save_model_set(self.model, ms, replay_buffer=self.save_replay_buffer)
            if self.verbose >= 1:
                print(f"checkpoint {ms.model}")
        return True


class StopOnSignal(BaseCallback):
    """Turns the first SIGINT/SIGTERM into the end of ``learn`` at the next env step.

    Install it before anything slow (``install()``): the signal is remembered even before
    training starts.  A second signal exits at once (``SystemExit(128 + signum)``); the
    atomic writes leave every saved file whole either way.
    """

    def __init__(self):
        super().__init__()
        self.signum: int | None = None

    def install(self) -> StopOnSignal:
        """Catch SIGINT and SIGTERM (previous handlers kept for :meth:`uninstall`); ``self``."""
        self._previous = {
            s: signal.signal(s, self._handler) for s in (signal.SIGINT, signal.SIGTERM)
        }
        return self

    def uninstall(self) -> None:
        """Give the process its handlers back (``train.main`` may run inside a test)."""
        for s, h in getattr(self, "_previous", {}).items():
            signal.signal(s, h)
        self._previous = {}

    def _handler(self, signum, frame):
        if self.signum is not None:
            raise SystemExit(128 + signum)
        self.signum = signum

    @property
    def stopped(self) -> bool:
        """Whether a signal has come (``learn`` then ends at the next env step)."""
        return self.signum is not None

    def _on_step(self) -> bool:
        return self.signum is None

    @classmethod
    def around(cls, main, argv) -> int:
        """``main(argv, stop)`` with a fresh instance installed first and uninstalled after.

        Installed before anything slow: a signal during the imports still counts.
        """
        stop = cls().install()
        try:
            return main(argv, stop)
        finally:
            stop.uninstall()


class ProgressPrinter(BaseCallback):
    """A line every ``every`` seconds (and at 10 % steps of the run).

    Steps, steps/s, the mean return and time in zone of the last episodes.
    """

    def __init__(self, total: int, every: float = 30.0, printer=print):
        super().__init__()
        self.total, self.every, self.printer = total, every, printer
        self._t0 = self._last = 0.0
        self._start_steps = 0
        self._next_tenth = 1

    def _on_training_start(self) -> None:
        self._t0 = self._last = time.perf_counter()
        self._start_steps = self.model.num_timesteps

    def _on_step(self) -> bool:
        now = time.perf_counter()
        done = self.model.num_timesteps
        tenth = int(10 * done / self.total) if self.total else 10
        if now - self._last >= self.every or tenth >= self._next_tenth:
            self._next_tenth = tenth + 1
            self._last = now
            rate = (done - self._start_steps) / max(now - self._t0, 1e-9)
            eps = list(self.model.ep_info_buffer or [])
            ret = f"{np.mean([e['r'] for e in eps]):.2f}" if eps else "-"
            tz = _means(eps).get("time_in_zone_pct")
            self.printer(
                f"{done}/{self.total} steps ({100 * done / self.total:.0f} %), "
                f"{rate:.0f} steps/s, episode return {ret}, time in zone "
                f"{'-' if tz is None else f'{tz:.1f} %'}"
            )
        return True
