"""Minari datasets of every tuner: ``python -m agents.datasets`` (``build.py``)."""
