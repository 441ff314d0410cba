"""servo-tune: a reference environment for learning to tune an electrohydraulic servo.

Importing the package registers ``ServoTuning-v0`` with Gymnasium (entry point
``servo_env.envs.single:ServoTuningEnv``, vector entry point
``servo_env.envs.vector:ServoTuningVectorEnv``, ``max_episode_steps=200``)::

    import gymnasium as gym
    import servo_env  # noqa: F401

    env = gym.make("ServoTuning-v0")
    venv = gym.make_vec("ServoTuning-v0", num_envs=64)

The public classes are exported lazily (``servo_env.ServoTuningEnv`` etc.), so
that importing the package costs only the registration.
"""

from __future__ import annotations

import importlib

from gymnasium.envs.registration import register, registry

ENV_ID = "ServoTuning-v0"
MAX_EPISODE_STEPS = 200

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="servo_env.envs.single:ServoTuningEnv",
        vector_entry_point="servo_env.envs.vector:ServoTuningVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

_EXPORTS = {
    "ServoTuningEnv": "tuning_env",
    "EnvConfig": "tuning_env",
    "TuningCore": "tuning_env",
    "ServoTuningVectorEnv": "vec_env",
    "ServoTuningVecEnv": "sb3_vec_env",
    "Scenario": "scenario",
    "ScenarioGenerator": "scenario",
    "RandomScenarios": "scenario",
    "FixedScenarios": "scenario",
    "nominal_scenarios": "scenario",
    "save_scenarios": "scenario",
    "load_scenarios": "scenario",
    "RewardFunction": "reward",
    "ZoneMarginReward": "reward",
    "GainSubjectToPeakReward": "reward",
    "SensorModel": "sensors",
}

# ServoTuningVecEnv is importable by name but kept out of ``*``: it imports SB3 and torch.
__all__ = ["ENV_ID", "MAX_EPISODE_STEPS", *(k for k in _EXPORTS if k != "ServoTuningVecEnv")]


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
