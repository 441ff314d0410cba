servo_env/ServoTuning-v1:
  n_envs: 32
  n_timesteps: 2200000
  policy: MlpPolicy
  frame_stack: 4
  normalize: false
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.3
  gae_lambda: 0.9
  learning_rate: lin_5e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(features_extractor_class=importlib.import_module('agents.learning.features').IdentifiedSignals,
    features_extractor_kwargs=dict(n_samples=16, features_dim=256, extras=0, windows=(1,
    2, 4), ramp=True, float64=True), net_arch=dict(pi=[256, 256], vf=[256, 256]),
    log_std_init=-1.5)
