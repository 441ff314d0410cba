conf_file: null
no_progress: true
out: runs/step_floor_s5
seed: 5
