conf_file: null
no_progress: true
out: runs/step_floor_s2
seed: 2
