"""Small refusals: a clear error (exit 2 for a CLI) instead of a traceback or a hang.

Issue 21, item 7: each case is one call that used to raise an unnamed exception, block,
run for minutes, or destroy outputs before refusing.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from agents.benchmark import evaluate
from agents.common import scenario_sets
from agents.learning import train
from servo_env.atlas.atlas import Atlas
from servo_env.atlas.source import default_path
from servo_env.cli import atlas as atlas_cli
from servo_env.cli import bode as bode_cli
from servo_env.cli import zone as zone_cli
from servo_env.common.fileio import atomic_write, remove_dead_temporaries
from servo_env.envs.single import ServoTuningEnv
from servo_env.scenarios.file import load_scenarios, save_scenarios
from servo_env.scenarios.scenario import Scenario

REPO = Path(__file__).resolve().parent.parent


def _exit(fn, argv, capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as e:
        fn(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return e.value.code, err


# --- servo-evaluate: refusals before the old outputs go ------------------------------


@pytest.fixture
def old_outputs(tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    for name in evaluate.OUTPUTS:
        (out / name).write_text("old")
    return out


def _kept(out: Path) -> bool:
    return all((out / n).read_text() == "old" for n in evaluate.OUTPUTS)


@pytest.mark.parametrize("horizon", ["2000000", "1000000", "inf", "nan", "1e400"])
def test_evaluate_refuses_a_huge_horizon_and_keeps_the_old_outputs(old_outputs, capsys, horizon):
    argv = ["--policies", "fixed", "--horizon", horizon, "--out", str(old_outputs)]
    code, err = _exit(evaluate.main, argv, capsys)
    assert code == 2
    assert "argument --horizon: must be an integer in [1, 10000]" in err
    assert _kept(old_outputs)


@pytest.mark.parametrize("groups", ["abc", 5, ["nominal"], [1] * 16, [""] * 16])
def test_evaluate_refuses_malformed_groups_and_keeps_the_old_outputs(
    old_outputs, tmp_path, capsys, groups
):
    scen, _ = scenario_sets.load("val")
    path = tmp_path / "set.json"
    save_scenarios(path, scen, {"groups": groups})
    argv = ["--policies", "fixed", "--scenarios", str(path), "--out", str(old_outputs)]
    code, err = _exit(evaluate.main, argv, capsys)
    assert code == 2
    assert "meta.groups" in err
    assert str(path) in err
    assert _kept(old_outputs)


def test_evaluate_names_the_file_and_scenario_outside_the_atlas(old_outputs, tmp_path, capsys):
    scen, _ = scenario_sets.load("val")
    path = tmp_path / "set.json"
    save_scenarios(path, [*scen[:3], Scenario.constant(0.9, 0.1, name="far")])
    argv = ["--policies", "fixed", "--scenarios", str(path), "--out", str(old_outputs)]
    code, err = _exit(evaluate.main, argv, capsys)
    assert code == 2
    assert str(path) in err
    assert "scenarios[3] ('far')" in err
    assert "v_off" in err
    assert _kept(old_outputs)


@pytest.mark.parametrize(
    "argv", [["--timesteps", "inf"], ["--n-envs", "inf"], ["--n-envs", "100000"]]
)
def test_train_refuses_inf_and_huge_counts(tmp_path, capsys, argv):
    code, err = _exit(
        train.main, ["--out", str(tmp_path / "o"), "--timesteps", "64", *argv], capsys
    )
    assert code == 2
    assert f"argument {argv[0]}: must be an integer in [1," in err
    assert not (tmp_path / "o").exists()


def test_a_yaml_count_of_inf_is_a_clear_error(tmp_path, capsys):
    conf = tmp_path / "c.yml"
    conf.write_text("servo_env/ServoTuning-v1:\n  n_envs: .inf\n  n_timesteps: 64\n")
    code, err = _exit(train.main, ["-conf", str(conf), "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    assert "n_envs must be an integer" in err


# --- servo-zone: the outputs are checked before any is written -----------------------

ZONE = ["--v-off", "0.15", "--v-amp", "0.1", "--t-l", "0.058", "--p-r", "0.1"]


def test_zone_refuses_a_plot_it_cannot_save_before_writing_the_json(tmp_path, capsys):
    js, plot = tmp_path / "z.json", tmp_path / "p.txt"
    code, err = _exit(zone_cli.main, [*ZONE, "--json", str(js), "--plot", str(plot)], capsys)
    assert code == 2
    assert "--plot" in err
    assert ".png" in err
    assert not js.exists()
    assert not plot.exists()


def test_zone_refuses_one_path_for_two_outputs(tmp_path, capsys):
    p = tmp_path / "z.png"
    code, err = _exit(zone_cli.main, [*ZONE, "--json", str(p), "--plot", str(p)], capsys)
    assert code == 2
    assert "both name" in err
    assert not p.exists()


# --- scenario files: every refusal names the file ------------------------------------


def _scenario_file(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "s.json"
    p.write_text(body)
    return p


def test_a_deeply_nested_scenario_file_is_refused_by_name(tmp_path):
    p = _scenario_file(tmp_path, "[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match=f"scenario file {p}"):
        load_scenarios(p)


def test_an_empty_scenario_list_is_refused_by_name(tmp_path):
    p = _scenario_file(tmp_path, json.dumps({"format": 1, "scenarios": []}))
    with pytest.raises(ValueError, match=f"scenario file {p}.*empty"):
        load_scenarios(p)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=f"scenario file {fifo} is not a regular file"):
        load_scenarios(fifo)
    assert time.perf_counter() - t0 < 5


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_a_device_is_refused_without_reading_it():
    with pytest.raises(ValueError, match="scenario file /dev/zero is not a regular file"):
        load_scenarios("/dev/zero")


def test_an_oversized_scenario_file_is_refused_without_reading_it_all(tmp_path, monkeypatch):
    from servo_env.scenarios import file as scenario_file

    monkeypatch.setattr(scenario_file, "MAX_BYTES", 100)
    p = _scenario_file(tmp_path, " " * 101)
    with pytest.raises(ValueError, match="larger than 100 bytes"):
        load_scenarios(p)


# --- atlas files ----------------------------------------------------------------------


def _corruptions(tmp_path: Path) -> dict[str, Path]:
    good = Path(default_path()).read_bytes()
    cases = {
        "truncated": good[: len(good) // 2],
        "empty": b"",
        "junk": b"not an atlas at all",
    }
    out = {}
    for name, data in cases.items():
        p = tmp_path / f"{name}.npz"
        p.write_bytes(data)
        out[name] = p
    missing = tmp_path / "missing_member.npz"
    np.savez(missing, gain=np.zeros(3))
    out["missing member"] = missing
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, meta=np.array([{"a": 1}], dtype=object))
    out["pickled"] = pickled
    return out


def test_a_corrupt_atlas_is_a_value_error_naming_the_file(tmp_path):
    for name, p in _corruptions(tmp_path).items():
        with pytest.raises(ValueError, match=f"atlas {p}") as e:
            Atlas.load(p)
        assert "not a readable atlas" in str(e.value), name


def test_atlas_check_on_a_corrupt_file_is_a_usage_error(tmp_path, capsys):
    p = _corruptions(tmp_path)["truncated"]
    code, err = _exit(atlas_cli.main, ["--out", str(p), "--check", "3"], capsys)
    assert code == 2
    assert str(p) in err


# --- work bounded by what the model means --------------------------------------------


def test_a_scenario_frequency_beyond_the_model_is_refused():
    with pytest.raises(ValueError, match=r"w must be in \(0, 10\]"):
        Scenario.constant(0.2, 0.1, waveform="sine", w=1e5)
    Scenario.constant(0.2, 0.1, waveform="sine", w=10.0)  # the bound itself is fine


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--curve", "new:1000:0.1"], "X0 must be in [0.05, 2]"),
        (["--curve", "new:1e9:0.1"], "X0 must be in [0.05, 2]"),
        (["--curve", "new:0.379:1.5"], "P_R must be in [0, 1)"),
        (["--w", "0.05:1e6:10"], "STOP <= 10"),
        (["--png", "b.txt"], "--png"),
    ],
)
def test_bode_refuses_unbounded_work_at_once(capsys, argv, needle):
    t0 = time.perf_counter()
    code, err = _exit(bode_cli.main, argv, capsys)
    assert code == 2
    assert needle in err
    assert time.perf_counter() - t0 < 5


# --- a killed writer's debris ---------------------------------------------------------

_WRITER = """
import sys, time
from servo_env.common.fileio import atomic_write
with atomic_write(sys.argv[1]) as tmp:
    tmp.write_text("half")
    print("writing", flush=True)
    time.sleep(60)
"""


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_the_next_write_removes_a_killed_writers_temporary(tmp_path):
    target = tmp_path / "results.csv"
    live = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(target)], stdout=subprocess.PIPE, text=True
    )
    dead = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(target)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert live.stdout.readline().strip() == "writing"
        assert dead.stdout.readline().strip() == "writing"
        dead.send_signal(signal.SIGKILL)
        dead.wait(10)
        temps = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("."))
        assert len(temps) == 2
        # the live writer's file stays; the dead one's goes, at the next write
        assert remove_dead_temporaries(target) == 1
        with atomic_write(target) as tmp:
            tmp.write_text("whole")
        left = [p for p in tmp_path.iterdir() if p.name.startswith(".")]
        assert len(left) == 1
        assert target.read_text() == "whole"
    finally:
        live.kill()
        live.wait(10)
    with atomic_write(target) as tmp:
        tmp.write_text("again")
    assert [p.name for p in tmp_path.iterdir()] == ["results.csv"]


# --- the env's docstring tells the truth about pressures ------------------------------


def test_the_env_docstring_does_not_claim_a_vacuum_floor_for_the_thesis_model():
    """With the thesis's model (no floor) a pumped-out chamber goes below vacuum
    (tests/test_plant.py measures -0.136 P_s); the docs must not say otherwise."""
    doc = " ".join((ServoTuningEnv.__doc__ or "").split())
    assert "between vacuum" not in doc
    assert "below vacuum" in doc
    env_md = " ".join((REPO / "docs" / "env.md").read_text().split())
    assert "between vacuum" not in env_md
