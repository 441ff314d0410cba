"""``python -m agents.datasets``: a dataset is replaced only by a complete new one (issue 32).

Reproductions: ``--overwrite`` deleted the old dataset before the rebuild, so a kill
during it lost the dataset while ``datasets.json`` still listed it; a kill mid-write left
a dataset with ``"total_episodes": 0`` that failed to load and blocked the next run; a
malformed ``datasets.json`` was a traceback, sometimes after the build; ``--only ,``
built nothing and exited 0.

The old dataset is 2 episodes of the ``random`` tuner (about 2 s, shared by the module);
a rebuild of 3 episodes is killed by SIGKILL in a forked child at two points (mid-write,
and between the renames that swap the new dataset in), about a second each.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path

import pytest

from agents.datasets import build, staging

minari = pytest.importorskip("minari")

RANDOM = "servo_env/ServoTuning/random-v0"
ARGV = ["--episodes", "2", "--batch", "2", "--only", "random", "--no-progress"]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A datasets root holding the 2-episode ``random`` dataset, as built."""
    out = tmp_path_factory.mktemp("minari") / "root"
    before = os.environ.get("MINARI_DATASETS_PATH")
    assert build.main(["--out", str(out), *ARGV]) == 0
    yield out
    if before is None:
        os.environ.pop("MINARI_DATASETS_PATH", None)
    else:
        os.environ["MINARI_DATASETS_PATH"] = before


@pytest.fixture
def root(built, tmp_path):
    """A copy of the built root, for a test to damage."""
    out = tmp_path / "root"
    shutil.copytree(built, out)
    return out


def _episodes(root: Path) -> int:
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    return minari.load_dataset(RANDOM).total_episodes


def _exit_code(argv) -> int:
    with pytest.raises(SystemExit) as e:
        build.main(argv)
    return int(e.value.code)


def _kill_mid_write():
    """Die just after Minari wrote the new dataset's metadata (``total_episodes`` 0)."""
    import minari.dataset.minari_storage as ms

    real = ms.MinariStorage.update_metadata

    def update_metadata(self, *a, **k):
        real(self, *a, **k)
        os.kill(os.getpid(), signal.SIGKILL)

    ms.MinariStorage.update_metadata = update_metadata


def _kill_between_renames():
    """Die with the old dataset moved aside and the new one not yet in its place."""
    real = os.replace

    def replace(src, dst):
        real(src, dst)
        if str(dst).endswith(staging.OLD):
            os.kill(os.getpid(), signal.SIGKILL)

    os.replace = replace


@pytest.mark.skipif(not hasattr(os, "fork"), reason="the kill is a forked child's")
@pytest.mark.parametrize("kill", [_kill_mid_write, _kill_between_renames], ids=["write", "swap"])
def test_a_killed_rebuild_keeps_the_old_dataset_and_the_next_run_clears_up(root, kill, capsys):
    summary = (root / "datasets.json").read_text()
    argv = ["--out", str(root), *ARGV, "--overwrite", "--episodes", "3"]
    pid = os.fork()  # a child with this process's imports, killed by SIGKILL mid-rebuild
    if pid == 0:
        try:
            kill()
            build.main(argv)
        finally:
            os._exit(3)  # only if the kill did not come: never back into pytest
    _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status), f"the child exited with {os.waitstatus_to_exitcode(status)}"
    assert os.WTERMSIG(status) == signal.SIGKILL
    assert list(root.glob(".build-*"))  # the dead build's staging folder
    # The next run clears it up (here one that then refuses: the dataset exists).
    assert _exit_code(["--out", str(root), *ARGV]) == 2
    out = capsys.readouterr().out
    assert "removed .build-" in out
    assert ("restored " + RANDOM in out) == (kill is _kill_between_renames)
    assert not list(root.glob(".build-*"))
    assert _episodes(root) == 2  # the old dataset, whole
    assert (root / "datasets.json").read_text() == summary


def test_a_failed_rebuild_keeps_the_old_dataset(root, monkeypatch):
    from agents.datasets import collect

    summary = (root / "datasets.json").read_text()

    def fail(*a, **k):
        raise RuntimeError("the disk is full")

    monkeypatch.setattr(collect, "collect_batch", fail)
    with pytest.raises(RuntimeError, match="the disk is full"):
        build.main(["--out", str(root), *ARGV, "--overwrite"])
    assert not list(root.glob(".build-*"))
    assert _episodes(root) == 2
    assert (root / "datasets.json").read_text() == summary


@pytest.mark.parametrize(
    "text", ['{"a": 1', "[1, 2]", '{"x": 3}', "\xff\xfe"], ids=["cut", "list", "row", "bytes"]
)
def test_a_bad_summary_is_refused_before_any_build(tmp_path, capsys, text):
    out = tmp_path / "root"
    out.mkdir()
    (out / "datasets.json").write_bytes(text.encode("latin-1"))
    assert _exit_code(["--out", str(out), *ARGV]) == 2
    err = capsys.readouterr().err
    assert f"{out / 'datasets.json'} is not a datasets summary" in err
    assert sorted(p.name for p in out.iterdir()) == ["datasets.json"]


def test_only_naming_nothing_is_refused(tmp_path, capsys):
    out = tmp_path / "root"
    assert _exit_code(["--out", str(out), "--only", ","]) == 2
    assert "--only names no dataset" in capsys.readouterr().err
    assert not out.exists()


def test_a_rebuild_replaces_the_dataset_and_its_row(root):
    assert build.main(["--out", str(root), *ARGV, "--overwrite", "--episodes", "3"]) == 0
    assert _episodes(root) == 3
    assert json.loads((root / "datasets.json").read_text())[RANDOM]["episodes"] == 3
    assert not list(root.glob(".build-*"))
