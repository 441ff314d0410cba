# rl-zoo3 format: hyperparameters keyed by env id, read by servo-train and by
# `python -m rl_zoo3.train --algo ALGO --env servo_env/ServoTuning-v1 --gym-packages servo_env
# -conf agents/hyperparams/ALGO.yml`.  Strings are what zoo makes of them: `lin_X` a
# linear schedule, `normalize` and `policy_kwargs` Python expressions as zoo writes
# them (zoo evals them with nn, th and importlib in scope; servo-train parses them with
# the grammar of agents/runs/expressions.py), so our extractor is named by its import path.
servo_env/ServoTuning-v1:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: MlpLstmPolicy
  frame_stack: 1
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 128
  batch_size: 512
  n_epochs: 10
  gamma: 0.3
  gae_lambda: 0.9
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[128], vf=[128]), lstm_hidden_size=64, log_std_init=-1.0)"
