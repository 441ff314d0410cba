algo: ppo
batch_size: 1024
clip_range: 0.2
ent_coef: 0.0
env_id: ServoTuning-v0
env_kwargs: {}
frame_stack: 4
gae_lambda: 0.9
gamma: 0.3
learning_rate: <function linear_schedule.<locals>.value at 0x7fabf125c400>
max_grad_norm: 0.5
n_envs: 32
n_epochs: 10
n_steps: 128
n_timesteps: 2200000
normalize:
  norm_obs: true
  norm_reward: false
policy: MlpPolicy
policy_kwargs:
  features_extractor_class: <class 'agents.features.SignalStats'>
  features_extractor_kwargs:
    features_dim: 256
    n_samples: 16
  log_std_init: -1.5
  net_arch:
    pi:
    - 256
    - 256
    vf:
    - 256
    - 256
