"""numpy or torch: the array namespace of an argument, for code written once for both.

The env's reward and the agents' torque-balance kernel are written against the
operations numpy and torch share (``stack``/``cumsum``/``concat`` with ``axis=``,
``where``, ``clip``, ``linalg.solve``, ``swapaxes``, ``matmul``), so one implementation
serves the env (numpy) and a differentiable objective (torch).  torch is never
imported here: a torch tensor can only exist once torch is.
"""

from __future__ import annotations

import sys
from types import ModuleType
from typing import Any

import numpy as np

# A numpy array or a torch tensor: what the code written for both takes and returns.
# (Any, since torch is optional and its Tensor cannot be named without importing it.)
ArrayOrTensor = Any


def namespace(x: Any) -> ModuleType:
    """``torch`` if ``x`` is a torch tensor, else ``numpy``."""
    if type(x).__module__.split(".")[0] == "torch":
        return sys.modules["torch"]
    return np
