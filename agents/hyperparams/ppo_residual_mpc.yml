# Residual PPO on top of zone-mpc, in the realistic setting (agents/learning/residual.py):
# servo-train --conf-file agents/hyperparams/ppo_residual_mpc.yml.  RL fine-tuning from
# zero correction on the env's own reward: the policy starts at zone-mpc (the action
# layer is zeroed) and moves its set-points by at most `scale` per action coordinate.
# Small steps (scale 0.1, exploration e^-2.5, learning rate 1e-4): residual PPO on
# zone-adaptive at scale 0.25 lost its start to exploration noise
# (docs/data/residual_ppo_trials.json).  The env is make run's realistic one.
servo_env/ServoTuning-v1:
  n_envs: 16
  n_timesteps: 200000
  policy: MlpPolicy
  frame_stack: 4
  normalize: false
  residual: "dict(scale=0.1, base='zone-mpc', input_fit=True, load_ramp=True)"
  env_kwargs:
    sensors: rig
    rate_limits: [0.5, 0.2]
    relief_sag: 0.06
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  gamma: 0.7
  gae_lambda: 0.9
  learning_rate: lin_1e-4
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(features_extractor_class=importlib.import_module('agents.learning.features').IdentifiedSignals, features_extractor_kwargs=dict(n_samples=16, features_dim=256, extras=6), net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-2.5)"
