servo_env/ServoTracking-v0:
  env_kwargs:
    sensors: rig
    plant_spread: rig
  frames: 8
  width: 512
  layers: 2
  rounds: 4
  episodes: 256
  epochs: 30
  refit_epochs: 10
  batch_size: 512
  learning_rate: 0.001
  eval_episodes: 16
  label_floor: 1.0
