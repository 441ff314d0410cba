"""The benchmark's metrics: names, headers, their per-episode definitions, the interval.

Torch-free, so that a benchmark of baselines alone, the cards and the docs' generator
read the same definitions as the training monitor (``agents.learning.rl.ServoMonitor``).

Per episode of ``T`` steps, from the env's per-step infos (``servo_env.envs.reward``):

* ``episode_reward``: ``sum_k r_k``;
* ``time_in_zone_pct``: ``100 mean_k [M_k >= 0]``, ``M = min(A, B)`` the zone margin;
* ``zone_margin_db``: ``mean_k M_k``;
* ``gain_advantage_db``: ``mean_k A_k``, ``A = G - G_c``;
* ``peak_margin_db``: ``mean_k B_k``, ``B = P_c - P``;
* ``worst_peak_excess_db``: ``max_k max(0, -B_k)``;
* ``travel``: ``sum_k (|du_x0| + |du_p_r|)_k / 2``.

Over episodes: the mean and the 95 % Student-t half-width, :func:`ci95`.
"""

from __future__ import annotations

import numpy as np

HEADS = {
    "episode_reward": "episode reward",
    "time_in_zone_pct": "time in zone %",
    "zone_margin_db": "zone margin dB",
    "gain_advantage_db": "gain adv. dB",
    "peak_margin_db": "peak margin dB",
    "worst_peak_excess_db": "worst peak excess dB",
    "travel": "travel",
}
"""Each metric's column header in the benchmark's tables, in the tables' order."""
METRICS = tuple(HEADS)
DOMAIN_METRICS = METRICS[1:]
"""What :func:`domain_metrics` returns: every metric but the reward the env pays."""
KEY_METRICS = ("time_in_zone_pct", "zone_margin_db")
PAIRED_METRICS = ("episode_reward", *KEY_METRICS)
"""The paired comparisons' metrics: the key metrics and the episode reward."""
TARGETS = {"time_in_zone_pct": 0.95, "zone_margin_db": 0.85}
"""A tuner's share of the greedy oracle's key metrics that the report checks."""


def domain_metrics(in_zone, zone_margin, gain_adv, peak_margin, travel, axis=-1) -> dict:
    """An episode's :data:`DOMAIN_METRICS` from its per-step values (module docstring).

    Each argument holds the per-step values along ``axis``.
    """
    return {
        "time_in_zone_pct": 100.0 * np.mean(in_zone, axis=axis),
        "zone_margin_db": np.mean(zone_margin, axis=axis),
        "gain_advantage_db": np.mean(gain_adv, axis=axis),
        "peak_margin_db": np.mean(peak_margin, axis=axis),
        "worst_peak_excess_db": np.maximum(0.0, -np.asarray(peak_margin)).max(axis=axis),
        "travel": np.sum(travel, axis=axis),
    }


def ci95(x) -> tuple[float, float]:
    """Mean of ``x`` and its 95 % Student-t half-width, ``t_{0.975, n-1} s / sqrt(n)``.

    The half-width is 0 where it is undefined or nil: fewer than two values, or all equal.
    """
    from scipy import stats

    x = np.asarray(x, float)
    if len(x) < 2 or np.all(x == x[0]):
        return float(np.mean(x)), 0.0
    return float(np.mean(x)), float(stats.t.ppf(0.975, len(x) - 1) * stats.sem(x))
