"""PPO in one compiled loop (``agents.learning.jax_ppo``) against SB3's computations.

The pieces are checked against SB3 itself: the loop's GAE against ``RolloutBuffer``'s,
the normaliser against ``RunningMeanStd``, the network's features against the torch
``SignalStats``, the numpy inference of the saved file against the JAX network.  Cheap
(a few seconds together, the jitted pieces small); the short training run is ``slow``
(its compile, about a minute cold, is cached in ``.pytest_cache/d/jax``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

jax = pytest.importorskip("jax")
eqx = pytest.importorskip("equinox")
pytest.importorskip("optax")
jnp = jax.numpy

from agents.learning.jax_loop import Stats, gae  # noqa: E402
from agents.learning.jax_network import ActorCritic  # noqa: E402
from agents.learning.jax_policy import JaxPolicy, save_policy, window_stats  # noqa: E402
from servo_env.envs.interface import ObservationLayout  # noqa: E402

M = 16
FRAME = ObservationLayout(M).frame_size


def test_gae_matches_sb3_rollout_buffer():
    """Advantages and returns equal SB3's ``compute_returns_and_advantage`` (float32 rounding).

    Episodes end inside the rollout and at its last step, so that both of SB3's branches
    (``episode_starts[t + 1]`` and the final ``dones``) are used.
    """
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.buffers import RolloutBuffer

    rng = np.random.default_rng(3)
    t, n, gamma, lam = 9, 4, 0.3, 0.9
    rewards = rng.normal(size=(t, n)).astype(np.float32)
    values = rng.normal(size=(t, n)).astype(np.float32)
    dones = rng.random((t, n)) < 0.25
    dones[-1, 0] = True
    last = rng.normal(size=n).astype(np.float32)
    box = spaces.Box(-1, 1, (2,), np.float32)
    buf = RolloutBuffer(t, box, box, gae_lambda=lam, gamma=gamma, n_envs=n)
    buf.rewards[:] = rewards
    buf.values[:] = values
    buf.episode_starts[0] = 0.0
    buf.episode_starts[1:] = dones[:-1]  # a step after a done starts an episode
    buf.compute_returns_and_advantage(torch.as_tensor(last), dones[-1].astype(np.float32))
    adv, ret = jax.jit(gae, static_argnums=(4, 5))(
        rewards, values, dones.astype(np.float32), last, gamma, lam
    )
    np.testing.assert_allclose(np.asarray(adv), buf.advantages, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(ret), buf.returns, rtol=1e-5, atol=1e-6)
    assert np.abs(buf.advantages).max() > 0.5  # not a vacuous comparison


def test_stats_update_matches_running_mean_std():
    """Three batches through :class:`Stats` give SB3's ``RunningMeanStd`` mean and var."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    rng = np.random.default_rng(1)
    ref = RunningMeanStd(shape=(5,))
    s = Stats(jnp.zeros(5), jnp.ones(5), jnp.asarray(1e-4))
    for b in range(3):
        x = rng.normal(2.0 * b, 1.0 + b, size=(7, 5)).astype(np.float32)
        ref.update(x)
        s = s.update(jnp.asarray(x))
    np.testing.assert_allclose(np.asarray(s.mean), ref.mean, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(s.var), ref.var, rtol=1e-6)


def _network(key=0, features_dim=32):
    return ActorCritic(
        jax.random.key(key),
        n_samples=M,
        frame=FRAME,
        features_dim=features_dim,
        pi=(24, 24),
        vf=(16,),
        log_std_init=-1.5,
    )


def test_features_match_torch_signal_stats():
    """The features layer over ``window_stats`` equals torch ``SignalStats`` with its weights."""
    import torch
    from gymnasium import spaces

    from agents.learning.features import SignalStats

    net = _network()
    k = 4
    ext = SignalStats(spaces.Box(-10, 10, (k * FRAME,)), n_samples=M, features_dim=32)
    # a bias off zero (the initial one is), so that it is compared too
    net = eqx.tree_at(lambda m: m.features.bias, net, net.features.bias + 0.1)
    with torch.no_grad():
        ext.net[0].weight.copy_(torch.tensor(np.array(net.features.weight)))
        ext.net[0].bias.copy_(torch.tensor(np.array(net.features.bias)))
    obs = np.random.default_rng(2).normal(size=(5, k * FRAME)).astype(np.float32)
    want = ext(torch.as_tensor(obs)).detach().numpy()
    x = window_stats(jnp.asarray(obs), M, FRAME, jnp)
    got = np.asarray(jax.nn.relu(x @ net.features.weight.T + net.features.bias))
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    assert (want > 0).mean() > 0.2  # the ReLU passes a good part: a real comparison


def test_saved_policy_runs_the_network_in_numpy(tmp_path):
    """The file's numpy inference gives the JAX network's mean and value; actions in [-1, 1]."""
    net = _network(features_dim=48)
    k, n = 4, 6
    rng = np.random.default_rng(4)
    arrays = {
        **net.arrays(),
        "obs_mean": rng.normal(size=k * FRAME),
        "obs_var": rng.uniform(0.5, 2.0, size=k * FRAME),
        "clip_obs": np.asarray(10.0),
        "epsilon": np.asarray(1e-8),
    }
    path = tmp_path / "policy.npz"
    save_policy(path, arrays, {"frame_stack": k, "n_samples": M, "env_kwargs": {}})
    pol = JaxPolicy.load(path)
    x = rng.normal(size=(n, k * FRAME)).astype(np.float32)
    mu, v = net(jnp.asarray(x))
    mu_np, v_np = pol.forward(x)
    np.testing.assert_allclose(mu_np, np.asarray(mu), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(v_np, np.asarray(v), rtol=1e-4, atol=1e-5)
    frames = rng.normal(0, 30, size=(n, FRAME)).astype(np.float32)
    act, state = pol.predict(frames, episode_start=np.ones(n, bool))
    assert state is None
    assert act.shape == (n, 2)
    assert np.all(np.abs(act) <= 1.0)
    with pytest.raises(ValueError, match="frames of"):
        pol.predict(frames[:, :-1])
    bad = dict(arrays)
    del bad["value.weight"]
    np.savez(tmp_path / "bad.npz", **bad, format=1, meta=json.dumps({"frame_stack": k}))
    with pytest.raises(ValueError, match="not a jax_ppo policy"):
        JaxPolicy.load(tmp_path / "bad.npz")


def test_cli_refuses_bad_arguments(tmp_path, capsys):
    """A batch that does not divide the rollout, a zero env count: exit 2, nothing written."""
    from agents.learning import jax_ppo

    for argv in (["--n-envs", "3"], ["--n-envs", "0"], ["--seed", "-1"]):
        with pytest.raises(SystemExit) as e:
            jax_ppo.main([*argv, "--out", str(tmp_path / "run")])
        assert e.value.code == 2
    err = capsys.readouterr().err
    assert "batch_size 1024 must divide" in err
    assert "--n-envs" in err
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_short_training_runs_and_evaluates(tmp_path, request, monkeypatch):
    """Two updates of 8 envs: finite figures, the files, and the ``jax:`` evaluation path."""
    from agents.benchmark import evaluate, policy_specs, rollout
    from agents.common import scenario_sets
    from agents.learning import jax_ppo

    before = jax.config.read("jax_enable_x64")
    jax.config.update("jax_compilation_cache_dir", str(request.config.cache.mkdir("jax")))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    run = tmp_path / "run"
    try:
        argv = ["--seed", "3", "--out", str(run), "--n-envs", "8", "--timesteps", "2048"]
        assert jax_ppo.main([*argv, "--eval-freq", "1024", "--no-progress"]) == 0
    finally:
        jax.config.update("jax_enable_x64", before)
    rows = json.loads((run / "validation.json").read_text())
    assert [r["timesteps"] for r in rows] == [1024, 2048]
    for r in rows:
        assert all(np.isfinite(v) for v in r.values())
        assert r["validation_return"] < 0  # an untrained policy: far from the zone
    hist = np.load(run / "evaluations.npz")
    assert hist["results"].shape == (2, 16)
    np.testing.assert_allclose(hist["results"][-1].mean(), rows[-1]["validation_return"])
    assert rows[-1]["learning_rate"] == 0.0  # lin_5e-4 at the run's end, as SB3's schedule
    spec = policy_specs.parse_spec(f"mine=jax:{run / 'policy.npz'}")
    assert (spec.label, spec.kind) == ("mine", "jax")
    venv = rollout.make_eval_env(scenario_sets.load("test")[0][:2], 3)
    pol = policy_specs.make_policy(spec, venv)
    obs = venv.reset()
    for _ in range(3):
        act, _ = pol.predict(obs, episode_start=np.zeros(2, bool))
        assert act.shape == (2, 2)
        assert np.all(np.abs(act) <= 1.0)
        obs, reward, _, _ = venv.step(act)
        assert np.all(np.isfinite(reward))
    out = tmp_path / "eval"
    code = evaluate.main(
        ["--policies", spec_arg(run), "--episodes", "0:2", "--no-figures", "--out", str(out)]
    )
    assert code == 0
    assert "mine" in (out / "results.md").read_text()


def spec_arg(run) -> str:
    """The ``--policies`` item of the run's last policy."""
    return f"mine=jax:{run / 'policy.npz'}"


def test_evaluate_refuses_a_file_that_is_not_a_policy(tmp_path, capsys):
    """``jax:FILE`` of a missing or foreign file: exit 2 with the reason, no ``--out``."""
    from agents.benchmark import evaluate

    junk = tmp_path / "junk.npz"
    np.savez(junk, x=np.zeros(3))
    for path, why in ((tmp_path / "none.npz", "no jax_ppo policy at"), (junk, "not a jax_ppo")):
        with pytest.raises(SystemExit) as e:
            evaluate.main(["--policies", f"j=jax:{path}", "--out", str(tmp_path / "o")])
        assert e.value.code == 2
        assert why in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
