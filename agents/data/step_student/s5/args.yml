conf_file: agents/hyperparams/step_student.yml
no_progress: true
out: runs/step_ideal_s5
seed: 5
