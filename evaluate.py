"""``python evaluate.py`` is ``servo-evaluate``: the code is ``agents/benchmark/evaluate.py``."""

from agents.benchmark.evaluate import *  # noqa: F403 (tests and scripts use evaluate.main etc.)
from agents.benchmark.evaluate import main

if __name__ == "__main__":
    raise SystemExit(main())
