# rl-zoo3 format: hyperparameters keyed by env id, read by servo-train and by
# `python -m rl_zoo3.train --algo ALGO --env servo_env/ServoTuning-v1 --gym-packages servo_env
# -conf agents/hyperparams/ALGO.yml`.  Strings are what zoo makes of them: `lin_X` a
# linear schedule, `normalize` and `policy_kwargs` Python expressions as zoo writes
# them (zoo evals them with nn, th and importlib in scope; servo-train parses them with
# the grammar of agents/runs/expressions.py), so our extractor is named by its import path.
servo_env/ServoTuning-v1:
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
  policy_kwargs: "dict(features_extractor_class=importlib.import_module('agents.learning.features').SignalStats, features_extractor_kwargs=dict(n_samples=16, features_dim=256), net_arch=[256, 256])"
