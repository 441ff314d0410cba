"""What the agents share: the tuner registry, the fixed scenario sets and shipped-file paths."""
