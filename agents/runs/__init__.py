"""Run folders: their layout, hyperparameters in rl-zoo3's format, and legacy migration."""
