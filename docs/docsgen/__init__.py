"""The pieces of ``docs/generate.py``: data, and the tables of each page."""
