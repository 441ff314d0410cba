conf_file: null
no_progress: true
out: runs/step_floor_s3
seed: 3
