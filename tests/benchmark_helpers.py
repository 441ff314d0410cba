"""Helpers of the benchmark tuners' tests: the test set and its episodes, started; a load step."""

from __future__ import annotations

from agents.common.settings import options

REALISTIC = options("realistic")


def started(scen, kwargs):
    """The benchmark's vector env on ``scen`` (``rollout.make_eval_env``), reset as it is."""
    from agents.benchmark.rollout import make_eval_env

    venv = make_eval_env(scen, 200, kwargs)
    venv.seed(2026)
    venv.set_options([{"scenario": i} for i in range(len(scen))])
    venv.reset()
    return venv


def load_jump(t_l=(0.05, 0.16), at=8.0):
    """Two segments: the load jumps at ``at`` s, nothing else moves."""
    from servo_env.scenarios.scenario import Scenario

    return Scenario(
        duration=20.0,
        times=(0.0, at),
        v_off=(0.15, 0.15),
        v_off_rate=(0.0, 0.0),
        v_amp=(0.1, 0.1),
        v_amp_rate=(0.0, 0.0),
        t_l=t_l,
        t_l_rate=(0.0, 0.0),
        temp_times=(0.0,),
        temp_values=(45.0,),
        waveform="sine",
        w=0.5,
    )
