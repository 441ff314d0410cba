"""Statistics of the benchmark: aggregate over runs and episodes, and paired comparisons.

Every policy of a benchmark runs the same episodes, and a learned policy is trained
over several seeds (runs), so a metric of one policy is a ``(runs, episodes)`` array
(a deterministic controller has one run).  Following Agarwal et al. (NeurIPS 2021, the
estimators of their ``rliable``, here on numpy and scipy alone: rliable was archived in
October 2025):

* :func:`aggregate` -- the **interquartile mean** (IQM: the mean of the middle 50 %
  of all ``runs x episodes`` scores, robust to a few outlying episodes or seeds)
  and the mean, each with a 95 % **stratified bootstrap** percentile interval that
  resamples the episodes *and* the runs within each resampled episode (rliable's
  ``task_bootstrap=True``), so that the interval covers both seed and scenario
  variation;
* :func:`paired` -- policy ``a`` against policy ``b`` on the *same* episodes: the
  per-episode difference of the run means, its mean with a 95 % paired bootstrap
  interval over episodes (``scipy.stats.bootstrap``), the **Wilcoxon signed-rank
  test** (``scipy.stats.wilcoxon``, two-sided; it uses the pairing, which
  overlapping per-policy intervals ignore) and the probability of improvement
  ``P(a > b)`` (rliable's definition).

Every bootstrap draws from its own ``numpy.random.Generator`` seeded with
:data:`SEED`, so a report is reproducible to the digit and numpy's global generator
is neither read nor advanced.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

REPS = 2000
SEED = 0
LEVEL = 0.95


def _as_runs(x) -> np.ndarray:
    x = np.asarray(x, float)
    return x[None] if x.ndim == 1 else x


def iqm(x) -> float:
    r"""Interquartile mean of all entries of ``x``, ``(runs, episodes)`` or ``(episodes,)``.

    The 25 % trimmed mean of the ``N`` entries sorted, :math:`x_{(1)} \le \dots \le
    x_{(N)}`, with :math:`k = \lfloor N / 4 \rfloor` cut from each end:

    .. math:: \mathrm{IQM} = \frac{1}{N - 2k} \sum_{i=k+1}^{N-k} x_{(i)}

    (``scipy.stats.trim_mean(x, 0.25, axis=None)``, which is rliable's
    ``aggregate_iqm``).
    """
    return float(stats.trim_mean(_as_runs(x), 0.25, axis=None))


def _stratified_resamples(x: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """``(reps, runs, episodes)`` stratified resamples of ``x``, ``(runs, episodes)``.

    Resample ``b`` takes episodes :math:`e^*_j` (``j = 1..E``) uniformly with
    replacement and, for each, runs :math:`r^*_{ij}` (``i = 1..R``) uniformly with
    replacement: :math:`X^*_b[i, j] = X[r^*_{ij}, e^*_j]`.
    """
    runs, episodes = x.shape
    ep = rng.integers(episodes, size=(reps, 1, episodes))
    run = rng.integers(runs, size=(reps, runs, episodes))
    return x[run, ep]


def aggregate(scores: dict, reps: int = REPS) -> dict:
    r"""IQM and mean of each policy's scores, with 95 % stratified-bootstrap intervals.

    Parameters
    ----------
    scores : dict
        ``{name: array}``, each ``(runs, episodes)`` (or ``(episodes,)`` for one run).
    reps : int
        Bootstrap resamples per policy.

    Returns
    -------
    dict
        ``{name: {"iqm", "iqm_lo", "iqm_hi", "mean", "mean_lo", "mean_hi"}}`` (floats).

    Notes
    -----
    The point estimates are :func:`iqm` and the mean
    :math:`\bar X = \frac{1}{RE} \sum_{i,j} X_{ij}` of the ``R x E`` scores.  Each
    interval is the percentile interval :math:`[q_{0.025}, q_{0.975}]` of the
    statistic over ``reps`` stratified resamples :math:`X^*_b` (episodes resampled,
    then runs resampled within each resampled episode; rliable's
    ``get_interval_estimates(..., task_bootstrap=True)``), the quantiles interpolated
    linearly between order statistics (``np.percentile``'s default, as rliable's).

    ``scipy.stats.bootstrap`` is not used here: it resamples the observations of each
    sample along one axis, i.i.d. (or jointly, ``paired=True``), and cannot draw the
    runs of each resampled episode afresh, a two-level resample.  The resamples are
    drawn by numpy's ``Generator`` and the statistics vectorised over them
    (``scipy.stats.trim_mean`` along an axis).  Each policy has its own generator
    seeded with :data:`SEED`, so its interval does not depend on which other
    policies are in ``scores``, nor on their order.

    A constant array (the conventional loop against itself) has no spread: its
    intervals are the value itself, with no bootstrap.
    """
    alpha = 100 * (1 - LEVEL) / 2
    out = {}
    for k, v in scores.items():
        x = _as_runs(v)
        if np.ptp(x) == 0:  # summing a constant may move its last bit: report it as is
            c = float(x.flat[0])
            out[k] = {"iqm": c, "iqm_lo": c, "iqm_hi": c, "mean": c, "mean_lo": c, "mean_hi": c}
            continue
        xb = _stratified_resamples(x, reps, np.random.default_rng(SEED)).reshape(reps, -1)
        iqm_lo, iqm_hi = np.percentile(stats.trim_mean(xb, 0.25, axis=1), [alpha, 100 - alpha])
        mean_lo, mean_hi = np.percentile(xb.mean(axis=1), [alpha, 100 - alpha])
        out[k] = {
            "iqm": iqm(x),
            "iqm_lo": float(iqm_lo),
            "iqm_hi": float(iqm_hi),
            "mean": float(x.mean(axis=0).mean()),  # rliable's order: to the last bit
            "mean_lo": float(mean_lo),
            "mean_hi": float(mean_hi),
        }
    return out


def probability_of_improvement(a, b) -> float:
    r"""``P(a > b)``: how often a run of ``a`` beats a run of ``b`` on the same episode.

    ``a`` ``(R_a, E)`` and ``b`` ``(R_b, E)`` (or ``(E,)``).  The Mann-Whitney ``U``
    statistic of each episode's runs, normalised and averaged over the episodes
    (rliable's ``probability_of_improvement``), a tie counting a half:

    .. math:: P(a > b) = \frac{1}{E} \sum_{j=1}^{E} \frac{1}{R_a R_b}
              \sum_{i=1}^{R_a} \sum_{k=1}^{R_b}
              \left( [a_{ij} > b_{kj}] + \tfrac12 [a_{ij} = b_{kj}] \right)

    Counted directly, all pairs at once: a benchmark has a handful of runs.
    """
    a, b = _as_runs(a), _as_runs(b)
    x, y = a[:, None, :], b[None, :, :]
    return float(((x > y).mean(axis=(0, 1)) + 0.5 * (x == y).mean(axis=(0, 1))).mean())


def paired(a, b, reps: int = REPS) -> dict:
    r"""Policy ``a`` against policy ``b`` on the same episodes.

    Parameters
    ----------
    a, b : array_like
        ``(runs, episodes)`` or ``(episodes,)``; the runs may differ, the episodes must
        be the same ones, in the same order.
    reps : int
        Bootstrap resamples of the interval of ``diff``.

    Returns
    -------
    dict
        ``diff``: :math:`\bar d = \frac{1}{E} \sum_j d_j` of the per-episode
        differences of the run means, :math:`d_j = \bar a_{\cdot j} - \bar b_{\cdot j}`;
        ``diff_lo``, ``diff_hi``: its 95 % percentile bootstrap interval, episodes
        resampled (``scipy.stats.bootstrap``, a ``Generator`` seeded with :data:`SEED`);
        ``p_wilcoxon``: the two-sided Wilcoxon signed-rank test of the :math:`d_j`
        (zero differences dropped); ``prob_improvement``:
        :func:`probability_of_improvement`; ``wins``, ``ties``, ``losses``: episodes with
        :math:`d_j > 10^{-12}`, :math:`|d_j| \le 10^{-12}`, :math:`d_j < -10^{-12}`.

        When every :math:`d_j` is 0 (to ``np.allclose``) the interval is ``[0, 0]`` and
        ``p_wilcoxon`` is 1; with one episode they are NaN (nothing to resample or test).

    Raises
    ------
    ValueError
        If ``a`` and ``b`` have different numbers of episodes.
    """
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
            confidence_level=LEVEL,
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
        "prob_improvement": probability_of_improvement(a, b),
        "wins": int((d > 1e-12).sum()),
        "ties": int((np.abs(d) <= 1e-12).sum()),
        "losses": int((d < -1e-12).sum()),
    }
