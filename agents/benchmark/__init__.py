"""The benchmark of tuning policies: evaluation on the held-out set, statistics and report."""
