# rl-zoo3 format: hyperparameters keyed by env id, read by servo-train and by
# `python -m rl_zoo3.train --algo ALGO --env servo_env/ServoTuning-v1 --gym-packages servo_env
# -conf agents/hyperparams/ALGO.yml`.  Strings are what zoo makes of them: `lin_X` a
# linear schedule, `normalize` and `policy_kwargs` Python expressions as zoo writes
# them (zoo evals them with nn, th and importlib in scope; servo-train parses them with
# the grammar of agents/runs/expressions.py), so our extractor is named by its import path.
servo_env/ServoTuning-v1:
  n_envs: 32
  n_timesteps: !!float 2.2e6
  policy: MlpPolicy
  # 4 control intervals (0.4 s) of samples: at least one input cycle for w* >= 0.11.
  frame_stack: 4
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  # The reward scores the tuning just applied (plus its travel): the problem is
  # nearly a contextual bandit.  gamma 0.3 keeps the value targets low-variance
  # (validation return at 1 M steps, plain MLP: -2 to -5 with 0.9, 2 to 5 with 0.5).
  gamma: 0.3
  gae_lambda: 0.9
  # Linear decay to 0 (rl-zoo3 "lin_"): validation return 20 -> 26.7 against a constant 5e-4.
  learning_rate: lin_5e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(features_extractor_class=importlib.import_module('agents.learning.features').SignalStats, features_extractor_kwargs=dict(n_samples=16, features_dim=256), net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.5)"

# ServoTracking: the same stack and network; the reward again scores the interval just
# tuned (its loop settles within one 0.1 s step), so gamma stays low.
servo_env/ServoTracking-v0:
  n_envs: 32
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  frame_stack: 4
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.3
  gae_lambda: 0.9
  learning_rate: lin_5e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(features_extractor_class=importlib.import_module('agents.learning.features').SignalStats, features_extractor_kwargs=dict(n_samples=16, features_dim=256), net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.5)"
