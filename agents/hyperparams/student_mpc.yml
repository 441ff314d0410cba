# A residual student of zone-mpc in the ideal setting (python -m agents.learning.imitation
# --conf-file THIS): the DAgger student of agents/learning/imitation.py, trained on the
# env's reward through the atlas at the true condition (the margin objective, travel
# included), acting as a correction of zone-mpc (agents/baselines/receding.py:
# its identification restarting after a jump, the input from the command's sine fit, the
# load let ramp, then a receding-horizon plan): its action is u_base + 0.25 a, it
# starts at a = 0 and sees the base's identified condition and action beside the
# identification features.
servo_env/ServoTuning-v1:
  n_envs: 32
  n_timesteps: 2200000
  policy: MlpPolicy
  frame_stack: 4
  normalize: false
  residual: "dict(scale=0.25, base='zone-mpc', input_fit=True, load_ramp=True)"
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.3
  gae_lambda: 0.9
  learning_rate: lin_5e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(features_extractor_class=importlib.import_module('agents.learning.features').IdentifiedSignals, features_extractor_kwargs=dict(n_samples=16, features_dim=256, extras=6), net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.5)"
