"""gymnax-style spaces of the JAX twin: a ``Box`` that samples from a key."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp


@dataclass(frozen=True)
class Box:
    """The box ``[low, high]`` of ``shape`` and ``dtype`` (``gymnax.environments.spaces.Box``).

    ``sample(key)`` draws uniformly; ``contains(x)`` is a traced bool.
    """

    low: float
    high: float
    shape: tuple[int, ...]
    dtype: jnp.dtype

    def sample(self, key: jax.Array) -> jax.Array:
        """A uniform draw from the box."""
        return jax.random.uniform(key, self.shape, self.dtype, self.low, self.high)

    def contains(self, x: jax.Array) -> jax.Array:
        """Whether ``x`` has the box's shape and lies inside it."""
        x = jnp.asarray(x)
        if x.shape != self.shape:
            return jnp.asarray(False)
        return jnp.all((x >= self.low) & (x <= self.high))
