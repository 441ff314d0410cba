"""Statistics of the benchmark: aggregate over runs and episodes, and paired comparisons.

Every policy of a benchmark runs the same episodes, and a learned policy is trained
over several seeds (runs), so a metric of one policy is a ``(runs, episodes)`` array
(a deterministic controller has one run).  Following Agarwal et al. (NeurIPS 2021,
``rliable``):

* :func:`aggregate` -- the **interquartile mean** (IQM: the mean of the middle 50 %
  of all ``runs x episodes`` scores, robust to a few outlying episodes or seeds)
  and the mean, each with a 95 % **stratified bootstrap** interval from
  ``rliable.library.get_interval_estimates`` resampling runs within each episode
  *and* the episodes themselves (``task_bootstrap=True``), so that the interval
  covers both seed and scenario variation;
* :func:`paired` -- policy ``a`` against policy ``b`` on the *same* episodes: the
  per-episode difference of the run means, its mean with a 95 % paired bootstrap
  interval over episodes (``scipy.stats.bootstrap``), the **Wilcoxon signed-rank
  test** (``scipy.stats.wilcoxon``, two-sided; it uses the pairing, which
  overlapping per-policy intervals ignore) and rliable's probability of
  improvement ``P(a > b)``.

Bootstraps use a fixed seed, so a report is reproducible to the digit.  rliable's
``StratifiedBootstrap`` draws its resamples from numpy's *global* generator
(``np.random.choice``), whatever ``random_state`` it is given, so :func:`aggregate`
seeds that generator for the call and gives the caller its state back.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import stats

REPS = 2000
SEED = 0


def _as_runs(x) -> np.ndarray:
    x = np.asarray(x, float)
    return x[None] if x.ndim == 1 else x


def iqm(x) -> float:
    """Interquartile mean of all entries (rliable's ``aggregate_iqm``)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(_as_runs(x)))


def aggregate(scores: dict, reps: int = REPS) -> dict:
    """``{name: {"iqm", "iqm_lo", "iqm_hi", "mean", "mean_lo", "mean_hi"}}`` per policy.

    ``scores[name]``: ``(runs, episodes)`` (or ``(episodes,)`` for one run).
    """
    from rliable import library as rly
    from rliable import metrics

    def both(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    data = {k: _as_runs(v) for k, v in scores.items()}
    caller_state = np.random.get_state()  # noqa: NPY002  (rliable uses the legacy global)
    np.random.seed(SEED)  # noqa: NPY002  (rliable resamples from it: module docstring)
    try:
        with warnings.catch_warnings():
            # arch (rliable's bootstrap) warns that RandomState is deprecated; the fixed
            # seed is what makes the report reproducible.
            warnings.simplefilter("ignore", FutureWarning)
            point, ci = rly.get_interval_estimates(
                data,
                both,
                task_bootstrap=True,
                reps=reps,
                random_state=np.random.RandomState(SEED),
            )
    finally:
        np.random.set_state(caller_state)  # noqa: NPY002
    out = {}
    for k in data:
        if np.ptp(data[k]) == 0:  # a constant (the conventional): no spread to resample
            v = float(data[k].flat[0])
            out[k] = {"iqm": v, "iqm_lo": v, "iqm_hi": v, "mean": v, "mean_lo": v, "mean_hi": v}
            continue
        out[k] = {
            "iqm": float(point[k][0]),
            "iqm_lo": float(ci[k][0, 0]),
            "iqm_hi": float(ci[k][1, 0]),
            "mean": float(point[k][1]),
            "mean_lo": float(ci[k][0, 1]),
            "mean_hi": float(ci[k][1, 1]),
        }
    return out


def paired(a, b, reps: int = REPS) -> dict:
    """``a`` against ``b`` on the same episodes (module docstring).

    ``a``, ``b``: ``(runs, episodes)`` or ``(episodes,)``; the episodes must match.
    Returns ``diff`` (mean of ``a - b`` per episode), ``diff_lo``/``diff_hi`` (95 %),
    ``p_wilcoxon``, ``prob_improvement``, ``wins``/``ties``/``losses`` (episodes).
    """
    from rliable import metrics

    a, b = _as_runs(a), _as_runs(b)
    if a.shape[1] != b.shape[1]:
        raise ValueError(
            f"paired comparison needs the same episodes; got {a.shape[1]} and {b.shape[1]}"
        )
    d = a.mean(axis=0) - b.mean(axis=0)
    if np.allclose(d, 0.0):
        lo = hi = 0.0
        p = 1.0
    elif len(d) < 2:  # one episode: no spread to resample, nothing to test
        lo = hi = p = float("nan")
    else:
        res = stats.bootstrap(
            (d,),
            np.mean,
            n_resamples=reps,
            confidence_level=0.95,
            random_state=np.random.default_rng(SEED),
            method="percentile",
        )
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        p = float(stats.wilcoxon(d, zero_method="wilcox").pvalue)
    return {
        "diff": float(d.mean()),
        "diff_lo": lo,
        "diff_hi": hi,
        "p_wilcoxon": p,
        "prob_improvement": float(metrics.probability_of_improvement(a, b)),
        "wins": int((d > 1e-12).sum()),
        "ties": int((np.abs(d) <= 1e-12).sum()),
        "losses": int((d < -1e-12).sum()),
    }
