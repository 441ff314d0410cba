servo_env/ServoTuning-v1:
  n_envs: 16
  n_timesteps: 200704
  policy: MlpPolicy
  frame_stack: 4
  normalize: false
  residual: dict(scale=0.1, base='zone-mpc-valves', input_fit=True, load_ramp=True)
  env_kwargs:
    sensors: rig
    rate_limits:
    - 0.5
    - 0.2
    relief_sag: 0.06
    plant_spread: rig
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  gamma: 0.7
  gae_lambda: 0.9
  learning_rate: lin_1e-4
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(features_extractor_class=importlib.import_module('agents.learning.features').IdentifiedSignals,
    features_extractor_kwargs=dict(n_samples=16, features_dim=256, extras=6), net_arch=dict(pi=[256,
    256], vf=[256, 256]), log_std_init=-2.5)
