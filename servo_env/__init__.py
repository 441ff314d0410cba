"""servo-tune: a reference environment for learning to tune an electrohydraulic servo.

Importing the package registers ``servo_env/ServoTuning-v1`` with Gymnasium (entry
point ``servo_env.envs.single:ServoTuningEnv``, vector entry point
``servo_env.envs.vector:ServoTuningVectorEnv``, ``max_episode_steps=200``)::

    import gymnasium as gym
    import servo_env  # noqa: F401

    env = gym.make("servo_env/ServoTuning-v1")
    venv = gym.make_vec("servo_env/ServoTuning-v1", num_envs=64)

``ServoTuning-v0``, the same environment under its previous id, is registered too
for one release and warns (``servo_env.envs.deprecated``).

The public classes are exported lazily (``servo_env.ServoTuningEnv`` etc.), so that
importing the package costs only the registration.
"""

from __future__ import annotations

import importlib
from typing import Any

from gymnasium.envs.registration import register, registry

__version__ = "0.2.1"

ENV_ID = "servo_env/ServoTuning-v1"
LEGACY_ENV_ID = "ServoTuning-v0"  # deprecated alias of ENV_ID (removed in 0.3)
MAX_EPISODE_STEPS = 200

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="servo_env.envs.single:ServoTuningEnv",
        vector_entry_point="servo_env.envs.vector:ServoTuningVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
TRACKING_ID = "servo_env/ServoTracking-v0"
if TRACKING_ID not in registry:
    register(
        id=TRACKING_ID,
        entry_point="servo_env.envs.tracking.envs:ServoTrackingEnv",
        vector_entry_point="servo_env.envs.tracking.envs:ServoTrackingVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
if LEGACY_ENV_ID not in registry:
    register(
        id=LEGACY_ENV_ID,
        entry_point="servo_env.envs.deprecated:make_v0",
        vector_entry_point="servo_env.envs.deprecated:make_v0_vector",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

_EXPORTS = {
    "ServoTuningEnv": "envs.single",
    "EnvConfig": "envs.config",
    "EnvInterface": "envs.interface",
    "interface_of": "envs.interface",
    "ServoTuningVectorEnv": "envs.vector",
    "ServoTuningVecEnv": "envs.sb3",
    "Scenario": "scenarios.scenario",
    "ScenarioGenerator": "scenarios.generators",
    "RandomScenarios": "scenarios.generators",
    "FixedScenarios": "scenarios.generators",
    "nominal_scenarios": "scenarios.generators",
    "save_scenarios": "scenarios.file",
    "load_scenarios": "scenarios.file",
    "RewardFunction": "envs.reward",
    "ZoneMarginReward": "envs.reward",
    "GainSubjectToPeakReward": "envs.reward",
    "SensorModel": "model.sensors",
    "Atlas": "atlas.atlas",
    "ServoTrackingEnv": "envs.tracking.envs",
    "ServoTrackingVectorEnv": "envs.tracking.envs",
    "TrackingConfig": "envs.tracking.config",
}

# ServoTuningVecEnv is importable by name but kept out of ``*``: it imports SB3 and torch.
__all__ = [
    "ENV_ID",
    "LEGACY_ENV_ID",
    "MAX_EPISODE_STEPS",
    "TRACKING_ID",
    "__version__",
    *(k for k in _EXPORTS if k != "ServoTuningVecEnv"),
]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
