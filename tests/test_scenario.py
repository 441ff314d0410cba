"""Scenario validation: every invalid field is named, with its valid range."""

import math

import pytest

from servo_env.scenarios.generators import RandomScenarios
from servo_env.scenarios.scenario import Scenario

BASE = dict(
    duration=4.0,
    times=(0.0, 2.0),
    v_off=(0.2, 0.2),
    v_off_rate=(0.0, 0.0),
    v_amp=(0.1, 0.1),
    v_amp_rate=(0.0, 0.0),
    t_l=(0.058, 0.058),
    t_l_rate=(0.0, 0.0),
    temp_times=(0.0, 4.0),
    temp_values=(40.0, 50.0),
)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"duration": 0.0}, r"duration must be in \(0, inf\)"),
        ({"v_off": (0.2, math.nan)}, "v_off must be finite"),
        ({"phase": math.inf}, "phase must be finite"),
        ({"times": (0.5, 2.0)}, "times must start at 0"),
        ({"times": (0.0, 0.0)}, "strictly increasing"),
        ({"times": (0.0, 4.0)}, "< duration"),
        ({"v_amp": (0.1,)}, r"v_amp must have one entry per segment \(2\)"),
        ({"temp_values": (40.0,)}, "equal length"),
        ({"temp_times": (0.0, 0.0)}, "temp_times must start at 0 and increase strictly"),
        ({"waveform": "triangle"}, "waveform must be one of"),
        ({"w": -1.0}, r"w must be in \(0, 10\]"),
        ({"hold": 0.0}, r"hold must be in \(0, inf\) s"),
        # a ramp that ends below zero: the check is at both ends of every segment
        ({"v_amp_rate": (0.0, -0.06)}, r"v_amp must be in \[0, 1.5\]; got -0.02"),
        ({"v_off": (0.2, 1.45)}, r"\|v_off\| \+ v_amp must be in \[0, 1.5\].*got 1.55"),
        ({"t_l_rate": (0.5, 0.0)}, r"t_l must be in \[0, 1\); got 1.058"),
        ({"temp_values": (40.0, 130.0)}, r"temperature must be in \[.*\] degC; got 130"),
    ],
)
def test_invalid_scenarios_name_the_field_and_its_range(change, match):
    with pytest.raises(ValueError, match=match):
        Scenario(**{**BASE, **change})


def test_valid_edges_pass():
    """A ramp down to exactly zero amplitude, ``|v_off| + v_amp`` exactly at the rating."""
    sc = Scenario(**{**BASE, "v_amp_rate": (0.0, -0.05), "v_off": (0.2, 1.4)})
    # the ramp's end is the edge itself (0.1 - 0.05 * 2 s), and the envelope the rating
    end = sc.v_amp[-1] + sc.v_amp_rate[-1] * (sc.duration - sc.times[-1])
    assert end == pytest.approx(0.0, abs=1e-12)
    assert abs(sc.v_off[-1]) + sc.v_amp[-1] == pytest.approx(1.5)
    # one step past either edge is refused (test_invalid_scenarios_name_the_field_...)
    with pytest.raises(ValueError, match="v_amp must be in"):
        Scenario(**{**BASE, "v_amp_rate": (0.0, -0.0501), "v_off": (0.2, 1.4)})


def test_generated_scenarios_are_valid_and_round_trip():
    gen = RandomScenarios(waveform=("sine", "square", "two_step"))
    for sc in gen.sample_many(200, seed=3, duration=20.0, dt=0.1):
        again = Scenario.from_dict(sc.to_dict())
        assert again == sc
        assert all(isinstance(x, float) for x in again.times + again.temp_values)
