"""``ServoTuning-v0``: the previous id of ``servo_env/ServoTuning-v1``, kept for one release.

``ServoTuning-v0`` changed its default plant (to the thesis's equations, no vacuum
floor) in 0.1 without a new version; Gymnasium's rule is a new version for any
change of behaviour, so 0.2 registers the same environment as
``servo_env/ServoTuning-v1`` and keeps ``ServoTuning-v0`` as an alias that warns.
The two ids make identical environments.  ``ServoTuning-v0`` goes in 0.3.
"""

from __future__ import annotations

import warnings

from servo_env.envs.single import ServoTuningEnv
from servo_env.envs.vector import ServoTuningVectorEnv

MESSAGE = (
    "ServoTuning-v0 is deprecated and will be removed in servo-tune 0.3: its default "
    "plant changed to the thesis's equations (no vacuum floor) in 0.1 without a new "
    "version. Use gym.make('servo_env/ServoTuning-v1'): the same environment."
)


def make_v0(**kwargs) -> ServoTuningEnv:
    """``ServoTuningEnv(**kwargs)``, after a ``DeprecationWarning``."""
    warnings.warn(MESSAGE, DeprecationWarning, stacklevel=3)
    return ServoTuningEnv(**kwargs)


def make_v0_vector(**kwargs) -> ServoTuningVectorEnv:
    """``ServoTuningVectorEnv(**kwargs)``, after a ``DeprecationWarning``."""
    warnings.warn(MESSAGE, DeprecationWarning, stacklevel=3)
    return ServoTuningVectorEnv(**kwargs)
