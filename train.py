"""``python train.py`` is ``servo-train``: the code is ``agents/train.py`` (in the wheel)."""

from agents.train import *  # noqa: F403 (tests and scripts use train.main etc.)
from agents.train import main

if __name__ == "__main__":
    raise SystemExit(main())
