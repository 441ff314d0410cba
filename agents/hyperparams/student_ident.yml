# A student that corrects what zone-mpc identified, trained in the realistic setting
# (python -m agents.learning.imitation --conf-file THIS --objective imitate
#  --rounds 5 --steps-per-round 400): the DAgger student of agents/learning/imitation.py
# under agents/learning/residual.py with corrects="condition".  Each step zone-mpc
# (agents/baselines/receding.py) identifies the condition from the observations; the
# student moves that estimate by at most half of the extras' units (0.05 in v_off, v_amp
# and t_l, 7.5 degC), and zone-mpc plans at the corrected condition.  It is fitted to the
# true condition (DAgger: every visited observation labelled with the correction that
# would have named it), so it learns what the identification gets wrong under the rig's
# sensors, and the planner keeps the rate limits.  The env is the realistic one of
# `make run`: the rig's sensors, motorised set-points (0.5 x0/s, 0.2 p_r/s) and the relief
# valve's 6 % sag.
servo_env/ServoTuning-v1:
  n_envs: 32
  n_timesteps: 2200000
  policy: MlpPolicy
  frame_stack: 4
  normalize: false
  residual: "dict(scale=0.5, base='zone-mpc', corrects='condition')"
  env_kwargs:
    sensors: rig
    rate_limits: [0.5, 0.2]
    relief_sag: 0.06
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
