"""JAX twin (in progress)."""
