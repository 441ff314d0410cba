conf_file: agents/hyperparams/step_student.yml
no_progress: true
out: runs/step_ideal_s4
seed: 4
