conf_file: agents/hyperparams/step_student.yml
no_progress: true
out: runs/step_ideal_s3
seed: 3
