"""Offline tuner files (``evaluate.py --policies NAME=offline:F.pt``) checked at the door.

Reproductions of issue 32: with ``obs_std`` all zeros or ``frames`` 0, 3 or 1e9, the
evaluation crashed mid-run (``ValueError: actions must be finite``, exit code 1) after
deleting ``OUT/results.md`` and ``OUT/results.csv``; a complex ``obs_mean`` was accepted
silently; a bare tensor saved as the file was an ``IndexError``.  Each damaged copy of the
shipped ``bc.pt`` is now refused with exit code 2, the message naming the key, and the
old results stay as they were.  Each case is a refusal before any episode (well under a
second).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.benchmark import evaluate
from agents.common.paths import DATA
from agents.learning import offline

SHIPPED = DATA / "offline" / "bc.pt"


@pytest.fixture(scope="module")
def saved():
    return torch.load(SHIPPED, map_location="cpu", weights_only=True)


def _std_zero(s):
    return {**s, "obs_std": torch.zeros_like(s["obs_std"])}


def _complex_mean(s):
    return {**s, "obs_mean": s["obs_mean"].to(torch.complex64)}


def _nan_mean(s):
    m = s["obs_mean"].clone()
    m[7] = float("nan")
    return {**s, "obs_mean": m}


def _no_policy(s):
    return {k: v for k, v in s.items() if k != "policy"}


def _other_hidden(s):
    return {**s, "hidden": [64, 64]}


CASES = {
    "obs_std zero": (_std_zero, "obs_std must be > 0"),
    "frames 0": (lambda s: {**s, "frames": 0}, "frames must be an integer in [1, 64]"),
    "frames 1e9": (lambda s: {**s, "frames": 10**9}, "frames must be an integer in [1, 64]"),
    "frames 3": (
        lambda s: {**s, "frames": 3},
        "frames: its obs_mean holds 264 values, 3 frames of 88; this env's frames hold 66",
    ),
    "complex obs_mean": (_complex_mean, "obs_mean must be a 1-D tensor of real floats"),
    "nan obs_mean": (_nan_mean, "obs_mean holds NaN or inf"),
    "no policy": (_no_policy, "policy must be a dict of tensors"),
    "other hidden": (_other_hidden, "policy does not fit hidden [64, 64] and obs_mean's 264"),
    # 4.3e9 weights if the network were built before its shapes were compared
    "huge hidden": (lambda s: {**s, "hidden": [65536, 65536]}, "policy does not fit hidden"),
    "algo": (lambda s: {**s, "algo": "ppo"}, "algo must be 'bc' or 'iql'"),
    "steps": (lambda s: {**s, "steps": "many"}, "steps must be a number >= 0"),
    "bare tensor": (lambda s: s["obs_mean"], "holds a Tensor, not a tuner's dict"),
}


@pytest.fixture
def old_out(tmp_path):
    out = tmp_path / "R"
    out.mkdir()
    for name in ("results.md", "results.csv"):
        (out / name).write_text(f"old {name}\n")
    return out


def _refused(path, out, capsys) -> str:
    argv = ["--policies", f"x=offline:{path}", "--horizon", "5", "--out", str(out)]
    with pytest.raises(SystemExit) as e:
        evaluate.main(argv)
    assert e.value.code == 2
    for name in ("results.md", "results.csv"):
        assert (out / name).read_text() == f"old {name}\n"
    assert sorted(p.name for p in out.iterdir()) == ["results.csv", "results.md"]
    return capsys.readouterr().err


@pytest.mark.parametrize("case", list(CASES))
def test_a_damaged_tuner_file_is_refused_by_key_and_leaves_out_as_it_was(
    case, saved, tmp_path, old_out, capsys
):
    damage, needle = CASES[case]
    path = tmp_path / "tuner.pt"
    torch.save(damage(saved), path)
    err = _refused(path, old_out, capsys)
    assert needle in err
    assert "--policies: x" in err


def test_random_bytes_are_refused(tmp_path, old_out, capsys):
    path = tmp_path / "noise.pt"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    assert "is not an offline tuner" in _refused(path, old_out, capsys)


def test_the_shipped_file_passes_every_check(saved):
    pol = offline.OfflinePolicy(saved)
    pol.check_frame(66)
    with pytest.raises(ValueError, match="this env's frames hold 67"):
        pol.check_frame(67)
