"""A run's ``config.yml`` with a bad ``frame_stack`` or a malformed ``OrderedDict`` tag.

Reproductions (issue 32): ``frame_stack: abc`` was ``ValueError: invalid literal for int()``
and an ``OrderedDict`` tag holding ``[key, a, b]`` was ``ValueError: too many values to
unpack``, both tracebacks (exit code 1) under ``evaluate.py`` and ``python -m agents.runs
newest``.  Each is now exit code 2 naming the key or the tag.  The run is a copy of the
shipped ``ppo/s1`` (about a second for the first, the import of SB3; milliseconds after).
"""

from __future__ import annotations

import shutil

import pytest
import yaml

from agents.benchmark import evaluate
from agents.common.paths import DATA
from agents.runs import zoo_yaml

SHIPPED = DATA / "ppo" / "s1"
TAG = "!!python/object/apply:collections.OrderedDict"


@pytest.fixture
def run(tmp_path):
    out = tmp_path / "run"
    shutil.copytree(SHIPPED, out)
    return out


@pytest.mark.parametrize("value", ["abc", "2.5", "true", "1000", "-3", "[4]"])
def test_a_bad_frame_stack_is_refused_by_name(run, capsys, value):
    cfg = run / "config.yml"
    cfg.write_text(cfg.read_text().replace("frame_stack: 4", f"frame_stack: {value}"))
    argv = ["--policies", f"x={run / 'model.zip'}", "--out", str(run / "R")]
    with pytest.raises(SystemExit) as e:
        evaluate.main(argv)
    assert e.value.code == 2
    assert "frame_stack must be an integer in [1, 64]" in capsys.readouterr().err
    assert not (run / "R").exists()


MALFORMED = {
    "triple": f"{TAG}\n- [[servo_env/ServoTuning-v1, 1, 2]]\n",
    "scalar": f"{TAG} 7\n",
    "pair of a list": f"{TAG}\n- [[[a, b], 1]]\n",
    "not pairs": f"{TAG}\n- [3]\n",
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_a_malformed_ordered_dict_tag_is_a_yaml_error(tmp_path, case):
    path = tmp_path / "config.yml"
    path.write_text(MALFORMED[case])
    with pytest.raises(yaml.YAMLError, match="a malformed OrderedDict tag"):
        zoo_yaml.read_yaml(path)


def test_a_malformed_tag_in_a_run_is_refused_naming_the_file(run, capsys):
    (run / "config.yml").write_text(MALFORMED["triple"])
    argv = ["--policies", f"x={run / 'model.zip'}", "--out", str(run / "R")]
    with pytest.raises(SystemExit) as e:
        evaluate.main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"{run / 'config.yml'}" in err
    assert "a malformed OrderedDict tag" in err


def test_the_tag_as_zoo_writes_it_still_reads(tmp_path):
    path = tmp_path / "config.yml"
    path.write_text(f"{TAG}\n- - - frame_stack\n    - 4\n  - - n_envs\n    - 8\n")
    assert dict(zoo_yaml.read_yaml(path)) == {"frame_stack": 4, "n_envs": 8}
