"""servo_env/ServoTuning-v1 as a functional JAX environment (gymnax's convention).

An optional extra (``pip install servo-tune[jax]``)::

    import jax; jax.config.update("jax_enable_x64", True)
    import servo_env.jax as sj
    env, params = sj.make("servo_env/ServoTuning-v1")
    obs, state = env.reset(jax.random.key(0), params)
    action = env.action_space(params).sample(jax.random.key(1))
    obs, state, reward, done, info = env.step(jax.random.key(2), state, action, params)

``make`` takes the numba env's options; ``env.reset(key, params, scenario=s)`` starts
the ``Scenario`` the numba env takes as ``reset(options={"scenario": s})``.  float64 is
the default and needs JAX's 64-bit mode, which importing this package does not switch
on (``make`` says so); ``dtype="float32"`` is the option.  ``docs/jax.md`` has the
integrator's choice and its agreement with the numba env.
"""

from servo_env.jax.env import ENV_ID, ServoTuning
from servo_env.jax.registration import make
from servo_env.jax.state import EnvParams, EnvState

__all__ = ["ENV_ID", "EnvParams", "EnvState", "ServoTuning", "make"]
