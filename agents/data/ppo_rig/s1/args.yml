algo: ppo
timesteps: null
seed: 1
n_envs: null
out: runs/ppo_rig_s1
conf_file: null
hyperparams: {}
env_kwargs:
  sensors: rig
  rate_limits:
  - 0.5
  - 0.2
  relief_sag: 0.06
eval_freq: null
checkpoint_freq: null
resume: null
no_progress: true
