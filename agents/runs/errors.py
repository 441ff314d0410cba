"""The error every run-folder tool raises."""

from __future__ import annotations


class RunError(ValueError):
    """A run folder or model that cannot be used as asked (the message says why)."""
