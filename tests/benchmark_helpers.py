"""Helpers of the benchmark tuners' tests: the test set and its episodes, started."""

from __future__ import annotations

REALISTIC = {"sensors": "rig", "rate_limits": (0.5, 0.2), "relief_sag": 0.06}


def started(scen, kwargs):
    """The benchmark's vector env on ``scen`` (``evaluate.make_eval_env``), reset as it is."""
    from agents.benchmark.evaluate import make_eval_env

    venv = make_eval_env(scen, 200, kwargs)
    venv.seed(2026)
    venv.set_options([{"scenario": i} for i in range(len(scen))])
    venv.reset()
    return venv
