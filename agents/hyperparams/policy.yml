# `policy`, the policy alone in the ideal setting (python -m agents.learning.imitation --conf-file THIS
# --objective margin --teacher zone-mpc --epochs 24 --seed K): the DAgger student of
# agents/learning/imitation.py.  Its rollouts mix zone-mpc's actions with its own
# (beta 1, 0.5, 0.25, then 0), and it is fitted to the env's reward through the atlas at
# the true condition of each visited step (the margin objective, travel included): the
# atlas, zone-mpc and the true condition are used to train it, never to run it.  It
# reads the stacked observations alone: their window statistics and the torque
# balance's least squares over the newest 1, 2 and 4 intervals and a ramping load's
# over all 4 (IdentifiedSignals, in float64), so that a jump in the load is named
# within one interval; normalize off, as that extractor needs the env's scaling.
# DAgger uses n_envs, frame_stack, normalize and the network; the PPO entries are
# what a fine-tuning with servo-train --init-policy would start from.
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
  policy_kwargs: "dict(features_extractor_class=importlib.import_module('agents.learning.features').IdentifiedSignals, features_extractor_kwargs=dict(n_samples=16, features_dim=256, extras=0, windows=(1, 2, 4), ramp=True, float64=True), net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.5)"
