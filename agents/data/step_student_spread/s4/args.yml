conf_file: null
no_progress: true
out: runs/step_floor_s4
seed: 4
