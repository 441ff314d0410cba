"""``python evaluate.py``: the same as ``servo-evaluate`` (``agents.benchmark.evaluate``)."""

from agents.benchmark.evaluate import main

if __name__ == "__main__":
    raise SystemExit(main())
