# rl-zoo3 style: hyperparameters keyed by env id.  Strings holding Python
# expressions (policy_kwargs, normalize) are evaluated as rl-zoo3 does.
ServoTuning-v0:
  n_envs: 16
  n_timesteps: !!float 1.2e6
  policy: MlpPolicy
  frame_stack: 4
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  # The reward scores the tuning just applied; gamma 0.9 (a 1 s horizon) is enough
  # for the travel penalty and the drift and keeps the value targets low-variance.
  gamma: 0.9
  gae_lambda: 0.9
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.0)"
