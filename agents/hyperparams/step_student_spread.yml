# step-student-spread: step-oracle learned by DAgger across the plant spread, rig sensors
# (python -m agents.learning.step_dagger --seed K --out agents/data/step_student_spread/sK).
# Each round labels every state of 256 training episodes with the next interval's reward
# of all 42 grid tunings (TrackingCore.preview, from the true state); round 0 follows
# step-oracle, rounds 1-3 the student.  Eight frames (0.8 s: two to eight periods of the
# references' square waves and sines) score better than four; the first fit runs 30
# epochs, each later one 10, warm-started on the rounds' aggregate.  The labels are
# clipped to within 1.0 of their row's best (label_floor), so that the fit ranks the top
# tunings rather than the worst (docs/data/step_student_trials.json has the trials).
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
  learning_rate: 1.0e-3
  eval_episodes: 16
  label_floor: 1.0
