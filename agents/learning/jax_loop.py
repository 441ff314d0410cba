"""The compiled loop of ``agents.learning.jax_ppo``: rollout, GAE and PPO updates in one ``jit``.

:class:`Trainer` holds, for one :class:`~agents.learning.jax_config.PPOConfig`, env and chunk
length, two compiled functions: ``init(key)``, the :class:`Runner` (network, optimiser,
``n_envs`` twins reset, their frame stacks, the normaliser), and ``run_chunk(runner)``,
``chunk`` updates in one ``lax.scan``.  An update is a ``lax.scan`` of ``n_steps``
``vmap``-ped env steps, :func:`gae`, and ``n_epochs`` ``lax.scan``-s over shuffled
minibatches.  The computations are SB3's PPO's (``agents.learning.jax_ppo``'s docstring).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from agents.learning.jax_config import PPOConfig

ADAM_EPS = 1e-5  # SB3's ActorCriticPolicy sets it for Adam in its constructor's body


def scheduled(s, progress_remaining):
    """SB3's ``LinearSchedule``: ``start + f (end - start) / end_fraction``, ``end`` past it.

    ``f = 1 - progress_remaining``; a constant has ``start == end``.
    """
    import jax.numpy as jnp

    start, end, frac = s
    f = 1.0 - progress_remaining
    return jnp.where(f > frac, end, start + f * (end - start) / frac)


def gae(rewards, values, dones, last_value, gamma: float, lam: float):
    """``(advantages, returns)`` of a rollout ``(T, n)`` (module docstring's recursion).

    ``dones[t]``: the episode ended at step ``t``; ``last_value`` ``(n,)`` the value of
    the observation after the last step.
    """
    import jax
    import jax.numpy as jnp

    def back(carry, x):
        adv_next, v_next = carry
        r, v, d = x
        live = 1.0 - d
        adv = r + gamma * v_next * live - v + gamma * lam * live * adv_next
        return (adv, v), adv

    zero = jnp.zeros_like(last_value)
    _, adv = jax.lax.scan(back, (zero, last_value), (rewards, values, dones), reverse=True)
    return adv, adv + values


class Stats(NamedTuple):
    """``RunningMeanStd`` of the stacked observation (float64 when JAX's x64 is on)."""

    mean: Any
    var: Any
    count: Any

    def update(self, x):
        """Chan's parallel update with the batch ``x`` ``(b, d)`` (SB3's ``update_from_moments``).

        ``delta = mean_b - mean``, ``n = count + b``: ``mean + delta b / n``, variance
        ``(var count + var_b b + delta^2 count b / n) / n``.
        """
        import jax.numpy as jnp

        bm, bv, bc = jnp.mean(x, 0), jnp.var(x, 0), x.shape[0]
        delta, tot = bm - self.mean, self.count + bc
        m2 = self.var * self.count + bv * bc + delta**2 * self.count * bc / tot
        return Stats(self.mean + delta * bc / tot, m2 / tot, tot)


class Runner(NamedTuple):
    """The loop's carry: the learner, the envs, their stacks, the normaliser, the key."""

    model: Any
    opt_state: Any
    env_state: Any
    stack: Any  # (n, k, frame) raw observations, float32 as SB3's VecFrameStack holds them
    obs: Any  # (n, d) the normalised stack the policy acts on
    stats: Stats
    ep_return: Any
    key: Any
    update: Any


class Trainer:
    """The compiled loop of the module docstring for one config, env and chunk length."""

    def __init__(self, cfg: PPOConfig, env, env_params, chunk: int):
        import jax
        import optax

        if cfg.rollout % cfg.batch_size:
            raise ValueError(
                f"batch_size {cfg.batch_size} must divide n_envs x n_steps = {cfg.rollout}"
            )
        self.cfg, self.env, self.params, self.chunk = cfg, env, env_params, int(chunk)
        self.frame = int(env.obs_dim)
        self.n_mb = cfg.rollout // cfg.batch_size
        per_update = cfg.n_epochs * self.n_mb

        def lr(count):
            return scheduled(cfg.learning_rate, self.progress_remaining(count // per_update))

        self.optimizer = optax.chain(
            optax.clip_by_global_norm(cfg.max_grad_norm),
            optax.scale_by_adam(eps=ADAM_EPS),
            optax.scale_by_learning_rate(lr),
        )
        self._step = jax.vmap(env.step, in_axes=(0, 0, 0, None))
        self._reset = jax.vmap(env.reset_env, in_axes=(0, None))
        self.init = jax.jit(self._init)
        self.run_chunk = jax.jit(self._chunk)

    def progress_remaining(self, update):
        """SB3's ``1 - num_timesteps / total`` at update ``update`` (after its rollout)."""
        return 1.0 - (update + 1) * self.cfg.rollout / self.cfg.n_timesteps

    def normalise(self, stats: Stats, stack):
        """``VecNormalize``'s observation of stacks ``(n, k, frame)``, float32."""
        import jax.numpy as jnp

        c = self.cfg
        x = stack.reshape(stack.shape[0], -1).astype(stats.mean.dtype)
        x = (x - stats.mean) / jnp.sqrt(stats.var + c.norm_epsilon)
        return jnp.clip(x, -c.clip_obs, c.clip_obs).astype(jnp.float32)

    def _init(self, key) -> Runner:
        import equinox as eqx
        import jax
        import jax.numpy as jnp

        from agents.learning.jax_network import ActorCritic

        c = self.cfg
        k_model, k_env, key = jax.random.split(key, 3)
        model = ActorCritic(
            k_model,
            n_samples=c.n_samples,
            frame=self.frame,
            features_dim=c.features_dim,
            pi=c.pi,
            vf=c.vf,
            log_std_init=c.log_std_init,
        )
        obs, st = self._reset(jax.random.split(k_env, c.n_envs), self.params)
        stack = jnp.zeros((c.n_envs, c.frame_stack, self.frame), jnp.float32)
        stack = stack.at[:, -1].set(obs.astype(jnp.float32))
        d = c.frame_stack * self.frame
        dt = jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32
        stats = Stats(jnp.zeros(d, dt), jnp.ones(d, dt), jnp.asarray(c.rms_epsilon, dt))
        stats = stats.update(stack.reshape(c.n_envs, -1).astype(dt))
        return Runner(
            model=model,
            opt_state=self.optimizer.init(eqx.filter(model, eqx.is_array)),
            env_state=st,
            stack=stack,
            obs=self.normalise(stats, stack),
            stats=stats,
            ep_return=jnp.zeros(c.n_envs, jnp.float32),
            key=key,
            update=jnp.zeros((), jnp.int32),
        )

    def _env_step(self, r: Runner, _):
        import jax
        import jax.numpy as jnp

        c = self.cfg
        key, k_act, k_env = jax.random.split(r.key, 3)
        mu, value = r.model(r.obs)
        noise = jax.random.normal(k_act, mu.shape, jnp.float32)
        action = mu + jnp.exp(r.model.log_std) * noise
        logp = r.model.log_prob(mu, action)
        clipped = jnp.clip(action, -1.0, 1.0).astype(self.env.dtype)
        obs, st, reward, done, info = self._step(
            jax.random.split(k_env, c.n_envs), r.env_state, clipped, self.params
        )
        final = info["final_obs"].astype(jnp.float32)
        ended = jnp.concatenate([r.stack[:, 1:], final[:, None]], axis=1)
        fresh = jnp.zeros_like(r.stack).at[:, -1].set(obs.astype(jnp.float32))
        stack = jnp.where(done[:, None, None], fresh, ended)
        stats = r.stats.update(stack.reshape(c.n_envs, -1).astype(r.stats.mean.dtype))
        _, v_final = r.model(self.normalise(stats, ended))
        truncated = info["truncated"] & ~info["integration_failed"]
        reward = reward.astype(jnp.float32)
        boot = reward + c.gamma * jnp.where(truncated, v_final, 0.0)
        ep = r.ep_return + reward
        out = {
            "obs": r.obs,
            "action": action,
            "logp": logp,
            "value": value,
            "reward": boot,
            "done": done.astype(jnp.float32),
            "ep_sum": jnp.sum(jnp.where(done, ep, 0.0)),
            "ep_n": jnp.sum(done),
            "failed": jnp.sum(info["integration_failed"]),
        }
        new = r._replace(
            env_state=st,
            stack=stack,
            obs=self.normalise(stats, stack),
            stats=stats,
            ep_return=jnp.where(done, 0.0, ep),
            key=key,
        )
        return new, out

    def _loss(self, model, mb, clip):
        import jax.numpy as jnp

        c = self.cfg
        mu, value = model(mb["obs"])
        logp = model.log_prob(mu, mb["action"])
        log_ratio = logp - mb["logp"]
        ratio = jnp.exp(log_ratio)
        adv = mb["adv"]
        if c.normalize_advantage:
            adv = (adv - adv.mean()) / (jnp.std(adv, ddof=1) + 1e-8)
        pg = -jnp.mean(jnp.minimum(adv * ratio, adv * jnp.clip(ratio, 1 - clip, 1 + clip)))
        v_loss = jnp.mean((mb["ret"] - value) ** 2)
        loss = pg - c.ent_coef * model.entropy() + c.vf_coef * v_loss
        aux = {
            "pg_loss": pg,
            "value_loss": v_loss,
            "approx_kl": jnp.mean(ratio - 1 - log_ratio),
            "clip_fraction": jnp.mean(jnp.abs(ratio - 1) > clip),
        }
        return loss, aux

    def _update(self, r: Runner, _):
        import equinox as eqx
        import jax
        import jax.numpy as jnp

        c = self.cfg
        r, roll = jax.lax.scan(self._env_step, r, None, length=c.n_steps)
        _, last_value = r.model(r.obs)
        adv, ret = gae(
            roll["reward"], roll["value"], roll["done"], last_value, c.gamma, c.gae_lambda
        )
        keys = ("obs", "action", "logp")
        flat = {k: roll[k].reshape(c.rollout, *roll[k].shape[2:]) for k in keys}
        flat["adv"], flat["ret"] = adv.reshape(-1), ret.reshape(-1)
        clip = scheduled(c.clip_range, self.progress_remaining(r.update))
        grad = eqx.filter_value_and_grad(self._loss, has_aux=True)

        def minibatch(carry, mb):
            model, opt_state = carry
            (_, aux), g = grad(model, mb, clip)
            upd, opt_state = self.optimizer.update(g, opt_state, eqx.filter(model, eqx.is_array))
            return (eqx.apply_updates(model, upd), opt_state), aux

        def epoch(carry, key):
            perm = jax.random.permutation(key, c.rollout)
            mbs = {
                k: v[perm].reshape(self.n_mb, c.batch_size, *v.shape[1:]) for k, v in flat.items()
            }
            return jax.lax.scan(minibatch, carry, mbs)

        key, k_perm = jax.random.split(r.key)
        (model, opt_state), aux = jax.lax.scan(
            epoch, (r.model, r.opt_state), jax.random.split(k_perm, c.n_epochs)
        )
        metrics = {k: v[-1, -1] for k, v in aux.items()}  # the last minibatch's, as SB3 logs
        metrics.update(
            reward=jnp.mean(roll["reward"]),
            ep_sum=jnp.sum(roll["ep_sum"]),
            ep_n=jnp.sum(roll["ep_n"]),
            failed=jnp.sum(roll["failed"]),
            learning_rate=scheduled(c.learning_rate, self.progress_remaining(r.update)),
        )
        r = r._replace(model=model, opt_state=opt_state, key=key, update=r.update + 1)
        return r, metrics

    def _chunk(self, r: Runner):
        """``chunk`` updates; past the run's last one an update is skipped (``lax.cond``)."""
        import jax

        def maybe(r, x):
            def skip(r, x):
                _, m = jax.eval_shape(self._update, r, x)
                return r, jax.tree_util.tree_map(lambda s: jax.numpy.zeros(s.shape, s.dtype), m)

            return jax.lax.cond(r.update < self.cfg.n_updates, self._update, skip, r, x)

        return jax.lax.scan(maybe, r, None, length=self.chunk)

    def policy_arrays(self, r: Runner) -> dict[str, np.ndarray]:
        """What ``agents.learning.jax_policy.save_policy`` writes of the runner's policy."""
        import jax

        stats = jax.device_get(r.stats)
        return {
            **r.model.arrays(),
            "obs_mean": np.asarray(stats.mean, np.float64),
            "obs_var": np.asarray(stats.var, np.float64),
            "clip_obs": np.asarray(self.cfg.clip_obs),
            "epsilon": np.asarray(self.cfg.norm_epsilon),
        }

    def meta(self, seed: int, timesteps: int) -> dict:
        """The policy file's ``meta``: the env's stack and options, and the run."""
        return {
            "algo": "ppo",
            "trainer": "agents.learning.jax_ppo",
            "frame_stack": self.cfg.frame_stack,
            "n_samples": self.cfg.n_samples,
            "env_kwargs": self.cfg.env_kwargs,
            "seed": seed,
            "timesteps": timesteps,
        }
