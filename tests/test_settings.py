"""agents.common.settings: the one naming of each setting, and the Makefile spelling it so."""

import pytest
from make_helpers import make_run_commands

from agents.benchmark.evaluate import build_parser
from agents.benchmark.tracking import env_options
from agents.common.settings import TRACKING, TUNING, options, tracking_options

# make run's report folders, by setting
TUNING_OUT = {"report": "ideal", "report/realistic": "realistic", "report/spread": "spread"}
TRACKING_OUT = {
    "report/tracking": "ideal",
    "report/tracking/rig": "rig",
    "report/tracking/spread": "spread",
}


def _flag(cmd, name, default=None):
    return cmd[cmd.index(name) + 1] if name in cmd else default


def test_make_run_evaluates_each_setting_with_its_options():
    seen = {}
    for cmd in make_run_commands():
        if cmd[1:2] == ["evaluate.py"]:
            args = build_parser().parse_args(cmd[2:])
            seen[TUNING_OUT[args.out]] = args.env_kwargs
    assert set(seen) == set(TUNING)
    for setting, kwargs in seen.items():
        assert kwargs == options(setting), setting


def test_make_run_tracks_each_setting_with_its_options():
    seen = {}
    for cmd in make_run_commands():
        if cmd[1:3] == ["-m", "agents.benchmark.tracking"]:
            sensors = _flag(cmd, "--sensors", "ideal")
            opts = env_options(sensors, _flag(cmd, "--plant-spread", "none"))
            seen[TRACKING_OUT[_flag(cmd, "--out")]] = opts
    assert set(seen) == set(TRACKING)
    for setting, kwargs in seen.items():
        assert kwargs == tracking_options(setting), setting


def test_the_spread_is_the_realistic_setting_plus_the_valves():
    assert options("spread") == {**options("realistic"), "plant_spread": "rig"}
    assert options("ideal") == {}


def test_options_are_fresh_dicts_and_the_tables_cannot_change():
    a = options("realistic")
    a["relief_sag"] = 0.5
    assert options("realistic")["relief_sag"] == 0.06
    with pytest.raises(TypeError):
        TUNING["realistic"]["relief_sag"] = 0.5  # type: ignore[index]


@pytest.mark.parametrize("fn", [options, tracking_options])
def test_an_unknown_setting_names_the_valid_ones(fn):
    with pytest.raises(ValueError, match=r"setting must be one of .*'spread'.*got 'rigg'"):
        fn("rigg")
