"""A model's ``VecNormalize`` statistics as data: ``vecnormalize.npz``, read without unpickling.

SB3 saves ``VecNormalize`` by pickling the whole wrapper (``vecnormalize.pkl``), and
loading it runs whatever the pickle names.  A run folder keeps the numbers instead, in
an ``.npz`` read with ``allow_pickle=False``::

    obs_mean (d,) float64, obs_var (d,) float64, obs_count ()   the observation's RunningMeanStd
    ret_mean (), ret_var (), ret_count ()                       the discounted return's
    clip_obs, clip_reward, gamma, epsilon ()                    the wrapper's settings
    norm_obs, norm_reward, training ()                          its flags (bool)
    format ()                                                   STATS_FORMAT

and :meth:`NormStats.wrap` rebuilds the wrapper around an env: a ``VecNormalize`` with
those settings whose ``obs_rms`` / ``ret_rms`` hold those numbers, so that it normalises
as the saved one did, ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)``,
bit for bit.  Only a ``Box`` observation is supported (``obs_rms`` one ``RunningMeanStd``,
not a dict of them): every env of this project has one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.runs.arrays import read_arrays
from agents.runs.errors import RunError

STATS_FORMAT = 1
_SCALARS = ("obs_count", "ret_mean", "ret_var", "ret_count", "clip_obs", "clip_reward", "gamma")
_FLAGS = ("norm_obs", "norm_reward", "training")


@dataclass(frozen=True)
class NormStats:
    """The numbers of one ``VecNormalize`` (module docstring)."""

    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_count: float
    ret_mean: float
    ret_var: float
    ret_count: float
    clip_obs: float
    clip_reward: float
    gamma: float
    epsilon: float
    norm_obs: bool
    norm_reward: bool
    training: bool

    @property
    def dim(self) -> int:
        """The number of observation values normalised."""
        return int(self.obs_mean.shape[-1])

    @classmethod
    def of(cls, vn) -> NormStats:
        """The statistics of the ``VecNormalize`` ``vn`` (its arrays copied).

        ``ValueError`` if it normalises a dict of observations.
        """
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        rms = getattr(vn, "obs_rms", None)
        if rms is None:  # norm_obs=False: SB3 keeps no observation statistics, nor do we
            rms = RunningMeanStd(shape=vn.observation_space.shape)
        if not isinstance(rms, RunningMeanStd):
            raise ValueError("VecNormalize of a dict of observations: not this project's envs")
        return cls(
            obs_mean=np.array(rms.mean, dtype=np.float64),
            obs_var=np.array(rms.var, dtype=np.float64),
            obs_count=float(rms.count),
            ret_mean=float(vn.ret_rms.mean),
            ret_var=float(vn.ret_rms.var),
            ret_count=float(vn.ret_rms.count),
            clip_obs=float(vn.clip_obs),
            clip_reward=float(vn.clip_reward),
            gamma=float(vn.gamma),
            epsilon=float(vn.epsilon),
            norm_obs=bool(vn.norm_obs),
            norm_reward=bool(vn.norm_reward),
            training=bool(vn.training),
        )

    def save(self, path) -> None:
        """Write the statistics as an ``.npz`` at ``path`` (the caller makes it atomic)."""
        arrays = {k: np.asarray(getattr(self, k)) for k in (*_SCALARS, "epsilon", *_FLAGS)}
        arrays.update(format=np.asarray(STATS_FORMAT), obs_mean=self.obs_mean, obs_var=self.obs_var)
        with open(path, "wb") as f:
            np.savez(f, allow_pickle=False, **arrays)

    def wrap(self, venv, *, training: bool | None = None, norm_reward: bool | None = None):
        """A ``VecNormalize`` around ``venv`` holding these statistics.

        ``training`` / ``norm_reward`` default to the saved flags.  :class:`RunError` if
        ``venv``'s observations are not the ``dim`` values the statistics normalise.
        """
        from stable_baselines3.common.running_mean_std import RunningMeanStd
        from stable_baselines3.common.vec_env import VecNormalize

        shape = tuple(venv.observation_space.shape or ())
        if shape != self.obs_mean.shape:
            raise RunError(
                f"the statistics normalise {self.obs_mean.shape} observations; the env "
                f"gives {shape}"
            )
        vn = VecNormalize(
            venv,
            training=self.training if training is None else training,
            norm_obs=self.norm_obs,
            norm_reward=self.norm_reward if norm_reward is None else norm_reward,
            clip_obs=self.clip_obs,
            clip_reward=self.clip_reward,
            gamma=self.gamma,
            epsilon=self.epsilon,
        )
        if self.norm_obs:  # else SB3 makes no obs_rms
            rms = vn.obs_rms
            if not isinstance(rms, RunningMeanStd):  # VecNormalize makes one for a Box
                raise RunError(f"the env's observations are not an array: {venv.observation_space}")
            rms.mean = self.obs_mean.copy()
            rms.var = self.obs_var.copy()
            rms.count = self.obs_count
        vn.ret_rms.mean = np.array(self.ret_mean, dtype=np.float64)
        vn.ret_rms.var = np.array(self.ret_var, dtype=np.float64)
        vn.ret_rms.count = self.ret_count
        return vn


def read_stats(path) -> NormStats:
    """The statistics saved at ``path``, checked; :class:`RunError` naming the file and key.

    Read with ``allow_pickle=False``: an object array (a pickle) is refused, not loaded.
    Each key must be there with its shape; every value finite, variances and counts >= 0.
    """
    path = Path(path)
    required = {"format", "obs_mean", "obs_var", "epsilon", *_SCALARS, *_FLAGS}
    arrays = read_arrays(path, "VecNormalize statistics", required)
    if arrays["format"].shape != () or int(arrays["format"]) != STATS_FORMAT:
        raise RunError(f"{path}: format {arrays['format']!r}, this version reads {STATS_FORMAT}")

    def real(key: str, ndim: int) -> np.ndarray:
        a = arrays[key]
        if a.ndim != ndim or a.dtype.kind not in "fiu" or not np.isfinite(a).all():
            raise RunError(
                f"{path}: {key} must be {'a vector' if ndim else 'a number'} of finite "
                f"reals; got dtype {a.dtype}, shape {a.shape}"
            )
        return a.astype(np.float64)

    mean, var = real("obs_mean", 1), real("obs_var", 1)
    if mean.shape != var.shape or mean.size == 0:
        raise RunError(f"{path}: obs_mean {mean.shape} and obs_var {var.shape} must match")
    nums = {k: float(real(k, 0)) for k in (*_SCALARS, "epsilon")}
    for key in ("obs_count", "ret_var", "ret_count", "clip_obs", "clip_reward", "epsilon"):
        if nums[key] < 0:
            raise RunError(f"{path}: {key} must be >= 0; got {nums[key]}")
    if (var < 0).any():
        raise RunError(f"{path}: obs_var must be >= 0")
    flags = {}
    for key in _FLAGS:
        a = arrays[key]
        if a.shape != () or a.dtype != np.bool_:
            raise RunError(f"{path}: {key} must be a bool; got dtype {a.dtype}, shape {a.shape}")
        flags[key] = bool(a)
    return NormStats(
        obs_mean=mean,
        obs_var=var,
        obs_count=nums["obs_count"],
        ret_mean=nums["ret_mean"],
        ret_var=nums["ret_var"],
        ret_count=nums["ret_count"],
        clip_obs=nums["clip_obs"],
        clip_reward=nums["clip_reward"],
        gamma=nums["gamma"],
        epsilon=nums["epsilon"],
        norm_obs=flags["norm_obs"],
        norm_reward=flags["norm_reward"],
        training=flags["training"],
    )
