# RL fine-tuning of the residual student (servo-train --conf-file THIS --init-policy
# agents/data/student_residual/sK/model.zip --seed K): PPO on the env's own episode
# reward, in the ideal setting, from the DAgger student of student_residual.yml (its
# features, actor and critic; the exploration noise is this run's log_std_init).  The
# residual, network and features are the student's, so its weights fit; the updates are
# the small ones of ppo_residual_mpc.yml (clip 0.1, lr 1e-4 falling to 0, five epochs),
# since a fine-tune should move the student, not relearn it.  The student's critic was
# never fitted (DAgger trains the actor), so ten rollouts fit it alone first
# (critic_warmup, agents/learning/warmup.py; 40,960 env steps beside the 200,000).
servo_env/ServoTuning-v1:
  n_envs: 16
  critic_warmup: 10
  n_timesteps: 200000
  policy: MlpPolicy
  frame_stack: 4
  normalize: false
  residual: "dict(scale=0.25, base='zone-adaptive-cd')"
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
