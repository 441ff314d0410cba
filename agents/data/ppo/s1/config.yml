# migrated by python -m agents.runs migrate
servo_env/ServoTuning-v1:
  batch_size: 1024
  clip_range: 0.2
  ent_coef: 0.0
  env_kwargs: {}
  frame_stack: 4
  gae_lambda: 0.9
  gamma: 0.3
  learning_rate: lin_5e-4
  max_grad_norm: 0.5
  n_envs: 32
  n_epochs: 10
  n_steps: 128
  n_timesteps: 2200000
  normalize: dict(norm_obs=True, norm_reward=False)
  policy: MlpPolicy
  policy_kwargs: dict(features_extractor_class=importlib.import_module('agents.learning.features').SignalStats,
    features_extractor_kwargs=dict(features_dim=256, n_samples=16), log_std_init=-1.5,
    net_arch=dict(pi=[256, 256], vf=[256, 256]))
