servo_env/ServoTracking-v0:
  n_envs: 32
  n_timesteps: 303104
  policy: MlpPolicy
  frame_stack: 4
  normalize: dict(norm_obs=True, norm_reward=False)
  env_kwargs:
    sensors: rig
    plant_spread: rig
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.3
  gae_lambda: 0.9
  learning_rate: lin_1e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(features_extractor_class=importlib.import_module('agents.learning.features').SignalStats,
    features_extractor_kwargs=dict(n_samples=16, features_dim=256), net_arch=dict(pi=[256,
    256], vf=[256, 256]), log_std_init=-2.75)
