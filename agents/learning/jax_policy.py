"""A policy trained by ``agents.learning.jax_ppo``, saved as arrays and run with numpy.

The file (``.npz``, read with ``allow_pickle=False``: nothing in it runs)::

    format ()                     POLICY_FORMAT
    meta ()                       JSON: frame_stack, n_samples, env_kwargs, and how it was trained
    obs_mean (d,), obs_var (d,)   the observation's running statistics (d = frame_stack x frame)
    clip_obs (), epsilon ()       clip((obs - mean) / sqrt(var + epsilon), +-clip_obs)
    features.weight, .bias        the window statistics' layer (ReLU)
    pi.I.weight, .bias            the actor's hidden layers (tanh), I = 0, 1, ...
    action.weight, .bias          the action mean (linear)
    vf.I.weight, .bias            the critic's hidden layers (tanh)
    value.weight, .bias           the value (linear)
    log_std (2,)                  the Gaussian's state-independent log standard deviation

This is SB3's ``MlpPolicy`` with the ``SignalStats`` features extractor
(``agents.learning.features``) shared by actor and critic, behind ``VecFrameStack`` and
``VecNormalize``, the stack of ``agents/hyperparams/ppo.yml``.  :func:`window_stats` is
the extractor's computation written once for numpy and ``jax.numpy`` (``xp``): the
trainer traces it, this module evaluates it.

:class:`JaxPolicy` is the benchmark's policy (``evaluate.py --policies NAME=jax:FILE``):
``predict`` as SB3's, its frame stack kept here (as ``OfflinePolicy`` keeps its own), the
deterministic action the mean, clipped to the action box as SB3 clips it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.runs.arrays import read_arrays
from agents.runs.errors import RunError
from servo_env.common.fileio import atomic_write
from servo_env.envs.interface import ObservationLayout

POLICY_FORMAT = 1
N_STATS = 5  # per signal: mean, std, min, max, last - first
N_SIGNALS = 5  # speed, p1, p2, command, p1 - p2
REQUIRED = ("format", "meta", "obs_mean", "obs_var", "clip_obs", "epsilon", "log_std")


def window_stats(obs, n_samples: int, frame: int, xp: Any = np):
    """``SignalStats``'s input: window statistics and the newest frame, ``(b, 25 + frame)``.

    ``obs`` ``(b, k frame)``, ``k`` stacked frames of ``frame`` values whose first
    ``4 n_samples`` are the four signals (``ObservationLayout``).  Per signal ``s`` of
    speed, ``p1``, ``p2``, command and ``p1 - p2`` over the window's ``k m`` samples:
    ``mean``, ``std`` (``ddof=1``, torch's), ``min``, ``max``, ``s[-1] - s[0]``.
    """
    b, m = obs.shape[0], n_samples
    k = obs.shape[1] // frame
    frames = obs.reshape(b, k, frame)
    sig = frames[:, :, : 4 * m].reshape(b, k, 4, m)
    sig = xp.transpose(sig, (0, 2, 1, 3)).reshape(b, 4, k * m)
    s = xp.concatenate([sig, sig[:, 1:2] - sig[:, 2:3]], axis=1)
    stats = [
        xp.mean(s, axis=-1),
        xp.std(s, axis=-1, ddof=1),
        xp.min(s, axis=-1),
        xp.max(s, axis=-1),
        s[..., -1] - s[..., 0],
    ]
    return xp.concatenate([*stats, frames[:, -1, :]], axis=1)


def n_features_in(n_samples: int, frame: int) -> int:
    """Width of :func:`window_stats`'s output."""
    del n_samples  # the statistics are per signal, whatever its length
    return N_STATS * N_SIGNALS + frame


def save_policy(path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write a policy file (module docstring) atomically; ``meta`` must be JSON."""
    out = {k: np.asarray(v) for k, v in arrays.items()}
    out["format"] = np.asarray(POLICY_FORMAT)
    out["meta"] = np.asarray(json.dumps(meta, sort_keys=True))
    JaxPolicy(out, Path(path))  # refuse to write what would not load
    with atomic_write(Path(path), suffix=".npz") as tmp:
        np.savez(tmp, allow_pickle=False, **out)


def _layer(w: dict, name: str, x: np.ndarray) -> np.ndarray:
    return x @ w[f"{name}.weight"].T + w[f"{name}.bias"]


class JaxPolicy:
    """A saved ``jax_ppo`` policy as a policy of the benchmark (``predict`` as SB3's).

    ``ValueError`` naming the key if the arrays are not a policy file's.
    """

    def __init__(self, arrays: dict, path: Path | None = None):
        self.path = path
        if int(arrays.get("format", -1)) != POLICY_FORMAT:
            raise ValueError(f"format must be {POLICY_FORMAT}; got {arrays.get('format')!r}")
        try:
            meta = json.loads(str(arrays["meta"]))
            self.frame_stack = int(meta["frame_stack"])
            self.n_samples = int(meta["n_samples"])
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"meta: {type(e).__name__}: {e}") from None
        self.meta = meta
        self.env_kwargs = dict(meta.get("env_kwargs") or {})
        self.algo = str(meta.get("algo", "ppo"))
        self.w = {k: np.asarray(v, np.float32) for k, v in arrays.items() if "." in k}
        self.n_pi = sum(1 for k in self.w if k.startswith("pi.") and k.endswith(".weight"))
        for key in (*REQUIRED, "features.weight", "action.weight", "value.weight"):
            if key not in arrays:
                raise ValueError(f"{key}: missing")
        self.log_std = np.asarray(arrays["log_std"], np.float32)
        self.mean = np.asarray(arrays["obs_mean"], np.float64)
        self.var = np.asarray(arrays["obs_var"], np.float64)
        self.clip_obs = float(arrays["clip_obs"])
        self.eps = float(arrays["epsilon"])
        d = self.mean.shape[0]
        if d % self.frame_stack or self.var.shape != (d,):
            raise ValueError(
                f"obs_mean/obs_var: {d} values are not {self.frame_stack} frames of one size"
            )
        self.frame = d // self.frame_stack
        n_in = n_features_in(self.n_samples, self.frame)
        if self.w["features.weight"].shape[1] != n_in:
            raise ValueError(
                f"features.weight: {self.w['features.weight'].shape[1]} inputs; the window "
                f"statistics of {self.frame}-value frames give {n_in}"
            )
        self._stack: np.ndarray | None = None
        self.rng = np.random.default_rng(0)

    @classmethod
    def load(cls, path) -> JaxPolicy:
        """The policy saved at ``path`` (``ValueError`` saying why it is not one)."""
        path = Path(path)
        try:
            return cls(read_arrays(path, "a jax_ppo policy", REQUIRED), path)
        except (RunError, KeyError, ValueError) as e:
            raise ValueError(f"{path} is not a jax_ppo policy ({type(e).__name__}: {e})") from None

    def check_frame(self, width: int) -> None:
        """A ``ValueError`` unless the policy reads frames of ``width`` values (an env's)."""
        layout = ObservationLayout(self.n_samples)
        if width != self.frame or layout.frame_size != self.frame:
            raise ValueError(
                f"it reads frames of {self.frame} values ({self.n_samples} samples); this "
                f"env's frames hold {width}"
            )

    def normalise(self, stacked: np.ndarray) -> np.ndarray:
        """``VecNormalize``'s observation: ``clip((x - mean) / sqrt(var + eps), +-clip_obs)``."""
        x = (stacked - self.mean) / np.sqrt(self.var + self.eps)
        return np.clip(x, -self.clip_obs, self.clip_obs).astype(np.float32)

    def forward(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(action mean (b, 2), value (b,))`` of normalised stacked observations ``x``."""
        w = self.w
        h = np.maximum(_layer(w, "features", window_stats(x, self.n_samples, self.frame)), 0.0)
        a, v = h, h
        for i in range(self.n_pi):
            a = np.tanh(_layer(w, f"pi.{i}", a))
        i = 0
        while f"vf.{i}.weight" in w:
            v = np.tanh(_layer(w, f"vf.{i}", v))
            i += 1
        return _layer(w, "action", a), _layer(w, "value", v)[:, 0]

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        """``(actions (n, 2), None)`` from raw observations ``(n, frame)``, frames kept here.

        A new episode's stack is zeros but its first frame (``VecFrameStack``'s);
        ``deterministic=False`` samples the Gaussian (``self.rng``).
        """
        obs = np.asarray(obs, dtype=np.float32)
        n, d = obs.shape
        self.check_frame(d)
        if self._stack is None or self._stack.shape[0] != n:
            self._stack = np.zeros((n, self.frame_stack, d), np.float32)
        if episode_start is not None:
            self._stack[np.asarray(episode_start, dtype=bool)] = 0.0
        self._stack = np.roll(self._stack, -1, axis=1)
        self._stack[:, -1] = obs
        mean, _ = self.forward(self.normalise(self._stack.reshape(n, -1)))
        if not deterministic:
            mean = mean + np.exp(self.log_std) * self.rng.standard_normal(mean.shape)
        return np.clip(mean, -1.0, 1.0).astype(np.float32), None
