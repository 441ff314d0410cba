# step-student: step-oracle learned by DAgger with ideal sensors and no plant spread
# (python -m agents.learning.step_dagger --conf-file agents/hyperparams/step_student.yml
#   --seed K --out agents/data/step_student/sK): step-student-spread's recipe
# (agents/hyperparams/step_student_spread.yml) in ServoTracking-v0's default setting.
servo_env/ServoTracking-v0:
  env_kwargs: {}
  frames: 8
  width: 512
  layers: 2
  rounds: 4
  episodes: 256
  epochs: 30
  refit_epochs: 10
  batch_size: 512
  learning_rate: 1.0e-3
  eval_episodes: 16
  label_floor: 1.0
