ServoTuning-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  frame_stack: 4
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.3
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto
  policy_kwargs: "dict(features_extractor_class=SignalStats, features_extractor_kwargs=dict(n_samples=16, features_dim=256), net_arch=[256, 256])"
