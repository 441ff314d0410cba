conf_file: /tmp/exp/floor1.yml
no_progress: true
out: runs/step_floor_s1
seed: 1
