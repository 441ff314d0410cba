"""The environments: config, batched core, single and vector envs, reward, reset and rendering."""
