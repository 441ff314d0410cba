"""Every command a model card prints runs on its folder: issue 32, item 4.

The cards' ``bash`` blocks are parsed back and each command is run as printed, with its
outputs moved into a temporary folder and its work cut to the smallest: ``evaluate.py``
on the validation scenarios for 2 steps, ``train.py`` for one tiny rollout, the DAgger
student for one step of one round, ``zoo-export`` as it is and ``rl_zoo3.enjoy`` for 2
steps.  A residual run's card prints no rl-zoo3 recipe (zoo-export refuses it).

Every seed's card prints its kind's commands with its own folder and seed, so one
folder of each kind runs; of its commands all but ``evaluate.py`` (5 s of statistics
even at 2 steps; ``tests/test_tools.py`` evaluates the shipped folders in the same
``NAME=ppo:MODEL`` form).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from agents.benchmark import evaluate
from agents.cards import __main__ as cards_cli
from agents.learning import imitation, train

ROOT = Path(__file__).resolve().parent.parent
FAST = ("ppo/s1", "ppo_rig/s1", "residual_mpc/s1", "residual_mpc_valves/s1", "student_mpc/s1")
KINDS = ("ppo", "ppo_rig", "student_mpc", "residual_mpc", "residual_mpc_valves")
FOLDERS = [f"{kind}/s{k}" for kind in KINDS for k in range(1, 6)]


def _commands(folder: str) -> list[list[str]]:
    text = (ROOT / "agents" / "data" / folder / "README.md").read_text(encoding="utf-8")
    return [
        line.split()
        for block in re.findall(r"```bash\n(.*?)```", text, re.S)
        for line in block.replace(" \\\n", " ").splitlines()
    ]


def _with(argv: list[str], flag: str, value: str) -> list[str]:
    """``argv`` with ``flag``'s value replaced by ``value``."""
    out = list(argv)
    out[out.index(flag) + 1] = value
    return out


def _run(argv: list[str], tmp: Path, monkeypatch) -> None:
    """One printed command, its outputs under ``tmp``, its work cut to the smallest."""
    assert argv[0] == ".venv/bin/python", argv
    args = argv[1:]
    if args[0] == "evaluate.py":
        rest = _with(args[1:], "--out", str(tmp / "eval"))
        assert evaluate.main([*rest, "--scenarios", "val", "--horizon", "2"]) == 0
    elif args[0] == "train.py":
        rest = _with(args[1:], "--out", str(tmp / "train"))
        small = ["--timesteps", "32", "--n-envs", "2", "-params", "n_steps:16", "batch_size:32"]
        small += ["--eval-freq", "-1", "--checkpoint-freq", "-1", "--no-progress"]
        assert train.main([*rest, *small]) == 0
    elif args[:2] == ["-m", "agents.learning.imitation"]:
        rest = _with(args[2:], "--out", str(tmp / "student"))
        small = ["--rounds", "1", "--steps-per-round", "1", "--epochs", "1"]
        assert imitation.main([*rest, *small]) == 0
    elif args[:3] == ["-m", "agents.cards", "zoo-export"]:
        assert cards_cli.main([*_with(args[2:], "--out", str(tmp / "zoo"))]) == 0
    elif args[:2] == ["-m", "rl_zoo3.enjoy"]:
        from rl_zoo3.enjoy import enjoy

        rest = _with(_with(args[2:], "-f", str(tmp / "zoo")), "-n", "2")
        monkeypatch.setenv("HF_HUB_OFFLINE", "1")
        monkeypatch.setattr(sys, "argv", ["enjoy", *rest])
        enjoy()
    else:
        raise AssertionError(f"a recipe this test does not know: {argv}")


def _generic(commands: list[list[str]]) -> list[str]:
    """The commands with the seed's number made ``K``: what every seed of a kind shares."""
    text = "\n".join(" ".join(c) for c in commands)
    return re.sub(r"(?<=[s_.])[1-5]\b|(?<=--seed )[1-5]\b", "K", text).splitlines()


def test_every_card_prints_the_recipe_of_its_kind():
    """So that running one card of each kind runs every card's commands."""
    for folder in FOLDERS:
        kind = folder.split("/")[0]
        assert _generic(_commands(folder)) == _generic(_commands(f"{kind}/s1")), folder


@pytest.mark.parametrize("folder", FAST)
def test_every_kind_of_card_prints_commands_that_run(folder, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    commands = _commands(folder)
    zoo = [c for c in commands if "zoo-export" in c or "rl_zoo3.enjoy" in c]
    residual = folder.startswith(("residual_mpc", "student_mpc"))
    assert len(zoo) == (0 if residual else 2)  # refused runs get no recipe, the others both
    assert sum("evaluate.py" in c for c in commands) == 1
    for argv in commands:
        if "evaluate.py" not in argv:
            _run(argv, tmp_path, monkeypatch)
