"""One writability probe for every output: a real file made and removed (issue 32).

Reproduction: ``servo-step --square 1 --json /proc/x.json`` passed the ``os.access``
pre-check and failed with ``FileNotFoundError`` after the work.  ``/proc`` refuses new
files to root too, so each tool below must refuse such an output with exit code 2 before
any work; each case is a refusal at the door (milliseconds to a second).
"""

from __future__ import annotations

import sys

import pytest

from servo_env.common.fileio import probe_writable, unwritable_reason

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="/proc is Linux's")


def test_the_probe_leaves_nothing_behind(tmp_path):
    assert probe_writable(tmp_path) is None
    assert list(tmp_path.iterdir()) == []
    assert "cannot write in /proc" in probe_writable("/proc")
    assert "cannot write in /proc" in unwritable_reason("/proc/new/x.json")


def _step(out):
    from servo_env.cli import step

    return step.main, ["--square", "1", "--json", f"{out}/x.json"]


def _bode(out):
    from servo_env.cli import bode

    return bode.main, ["--png", f"{out}/x.png"]


def _evaluate(out):
    from agents.benchmark import evaluate

    return evaluate.main, ["--policies", "fixed", "--horizon", "2", "--out", f"{out}/R"]


def _datasets(out):
    from agents.datasets import build

    return build.main, ["--out", f"{out}/D", "--only", "random", "--episodes", "2"]


def _offline(out):
    from agents.learning import offline

    return offline.main, ["--dataset", "servo_env/ServoTuning/random-v0", "--out", f"{out}/x.pt"]


def _train(out):
    from agents.learning import train

    return train.main, ["--out", f"{out}/run", "--timesteps", "64", "--n-envs", "2"]


def _tracking(out):
    from agents.benchmark import tracking

    return tracking.main, ["--out", f"{out}/T"]


@pytest.mark.parametrize("tool", [_step, _bode, _evaluate, _datasets, _offline, _train, _tracking])
@pytest.mark.parametrize("where", ["/proc", "/proc/self"])
def test_an_output_under_proc_is_refused_before_the_work(tool, where, capsys):
    main, argv = tool(where)
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert f"cannot write in {where}" in capsys.readouterr().err
