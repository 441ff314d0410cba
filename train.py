"""``python train.py``: the same as ``servo-train`` (the code is ``agents.learning.train``)."""

from agents.learning.train import main

if __name__ == "__main__":
    raise SystemExit(main())
