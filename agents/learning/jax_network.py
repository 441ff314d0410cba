"""SB3's ``MlpPolicy`` with the ``SignalStats`` extractor, as an equinox module.

:class:`ActorCritic` is the network of ``agents/hyperparams/ppo.yml``'s PPO: the window
statistics (``agents.learning.jax_policy.window_stats``, the extractor's computation
shared with numpy inference) through one linear layer with ReLU, shared by an actor and
a critic of tanh layers (``net_arch``), a linear action mean and value, and a
state-independent ``log_std`` (``log_std_init``).  Initialised as SB3 initialises it
(``ActorCriticPolicy`` with ``ortho_init``): orthogonal weights of gain ``sqrt(2)`` in
the extractor and the hidden layers, 0.01 for the action mean and 1 for the value; biases 0.

The Gaussian: ``log pi(a) = sum_i -(a_i - mu_i)^2 / (2 sigma_i^2) - log sigma_i -
log(2 pi) / 2``, entropy ``sum_i 1/2 + log(2 pi) / 2 + log sigma_i``.
"""

from __future__ import annotations

import itertools
import math
from typing import cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from agents.learning.jax_policy import n_features_in, window_stats

# ActorCriticPolicy._build's gains (SB3 hard-codes them there, not as arguments).
GAIN_HIDDEN = math.sqrt(2.0)
GAIN_ACTION = 0.01
GAIN_VALUE = 1.0


def _linear(key, n_in: int, n_out: int, gain: float) -> eqx.nn.Linear:
    lin = eqx.nn.Linear(n_in, n_out, key=key)
    w = jax.nn.initializers.orthogonal(gain)(key, (n_out, n_in), jnp.float32)
    lin = eqx.tree_at(lambda m: m.weight, lin, w)
    return eqx.tree_at(lambda m: m.bias, lin, jnp.zeros(n_out, jnp.float32))


def _apply(lin: eqx.nn.Linear, x: jax.Array) -> jax.Array:
    """``x W^T + b`` on a batch (``eqx.nn.Linear`` maps one vector)."""
    return x @ lin.weight.T + cast(jax.Array, lin.bias)  # every layer has one (_linear)


class ActorCritic(eqx.Module):
    """The actor-critic of the module docstring; ``__call__`` on one batch of observations."""

    features: eqx.nn.Linear
    pi: tuple[eqx.nn.Linear, ...]
    action: eqx.nn.Linear
    vf: tuple[eqx.nn.Linear, ...]
    value: eqx.nn.Linear
    log_std: jax.Array
    n_samples: int = eqx.field(static=True)
    frame: int = eqx.field(static=True)

    def __init__(
        self,
        key,
        *,
        n_samples: int,
        frame: int,
        features_dim: int,
        pi: tuple[int, ...],
        vf: tuple[int, ...],
        log_std_init: float,
        n_actions: int = 2,
    ):
        keys = iter(jax.random.split(key, 3 + len(pi) + len(vf)))
        self.n_samples, self.frame = int(n_samples), int(frame)
        n_in = n_features_in(n_samples, frame)
        self.features = _linear(next(keys), n_in, features_dim, GAIN_HIDDEN)
        sizes = (features_dim, *pi)
        self.pi = tuple(
            _linear(next(keys), a, b, GAIN_HIDDEN) for a, b in itertools.pairwise(sizes)
        )
        self.action = _linear(next(keys), sizes[-1], n_actions, GAIN_ACTION)
        sizes = (features_dim, *vf)
        self.vf = tuple(
            _linear(next(keys), a, b, GAIN_HIDDEN) for a, b in itertools.pairwise(sizes)
        )
        self.value = _linear(next(keys), sizes[-1], 1, GAIN_VALUE)
        self.log_std = jnp.full(n_actions, log_std_init, jnp.float32)

    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``(action mean (b, 2), value (b,))`` of normalised stacked observations ``(b, d)``."""
        x = window_stats(obs, self.n_samples, self.frame, jnp)
        h = jax.nn.relu(_apply(self.features, x))
        a, v = h, h
        for lin in self.pi:
            a = jnp.tanh(_apply(lin, a))
        for lin in self.vf:
            v = jnp.tanh(_apply(lin, v))
        return _apply(self.action, a), _apply(self.value, v)[:, 0]

    def log_prob(self, mu: jax.Array, actions: jax.Array) -> jax.Array:
        """The diagonal Gaussian's log density of ``actions`` (module docstring), ``(b,)``."""
        z = (actions - mu) * jnp.exp(-self.log_std)
        return jnp.sum(-0.5 * z**2 - self.log_std - 0.5 * math.log(2 * math.pi), axis=-1)

    def entropy(self) -> jax.Array:
        """The Gaussian's entropy (module docstring), a scalar."""
        return jnp.sum(0.5 + 0.5 * math.log(2 * math.pi) + self.log_std)

    def arrays(self) -> dict[str, np.ndarray]:
        """The weights under the names of ``agents.learning.jax_policy``'s file, as numpy."""
        out: dict[str, jax.Array | None] = {"log_std": self.log_std}
        named = [("features", self.features), ("action", self.action), ("value", self.value)]
        named += [(f"pi.{i}", lin) for i, lin in enumerate(self.pi)]
        named += [(f"vf.{i}", lin) for i, lin in enumerate(self.vf)]
        for name, lin in named:
            out[f"{name}.weight"], out[f"{name}.bias"] = lin.weight, lin.bias
        return {k: np.asarray(jax.device_get(v)) for k, v in out.items()}
