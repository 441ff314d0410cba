"""Run configurations the tool tests train: tiny PPO and SAC runs in rl-zoo3's format."""

from __future__ import annotations

EXTRACTOR = "importlib.import_module('agents.learning.features').SignalStats"
TINY_PPO = {
    "servo_env/ServoTuning-v1": {
        "n_envs": 4,
        "n_timesteps": 2048,
        "policy": "MlpPolicy",
        "frame_stack": 4,
        "normalize": "dict(norm_obs=True, norm_reward=False)",
        "n_steps": 64,
        "batch_size": 128,
        "n_epochs": 1,
        "gamma": 0.3,
        "learning_rate": "lin_5e-4",
        "policy_kwargs": f"dict(features_extractor_class={EXTRACTOR}, features_extractor_kwargs="
        f"dict(n_samples=16, features_dim=32), net_arch=dict(pi=[32], vf=[32]))",
    }
}
TINY_SAC = {
    "servo_env/ServoTuning-v1": {
        "n_envs": 2,
        "n_timesteps": 1024,
        "policy": "MlpPolicy",
        "frame_stack": 4,
        "normalize": "dict(norm_obs=True, norm_reward=False)",
        "buffer_size": 4000,
        "learning_starts": 256,
        "batch_size": 64,
        "gamma": 0.3,
        "train_freq": 1,
        "gradient_steps": 1,
        "policy_kwargs": f"dict(features_extractor_class={EXTRACTOR}, "
        f"features_extractor_kwargs=dict(n_samples=16, "
        f"features_dim=32), net_arch=[32])",
    }
}
