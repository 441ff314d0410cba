"""``python train.py`` is ``servo-train``: the code is ``agents/learning/train.py``."""

from agents.learning.train import *  # noqa: F403 (tests and scripts use train.main etc.)
from agents.learning.train import main

if __name__ == "__main__":
    raise SystemExit(main())
