"""A features extractor that reads ServoTuning-v0 observations as signals.

A stacked observation is ``frame_stack`` copies of ``[phi(m), p1(m), p2(m),
v_i(m), u_x0, u_p_r]`` (``servo_env.tuning_env``).  The condition a tuner must
recognise lives in statistics of the four signals over the whole window -- the
command's crest and trough give ``v_off`` and ``v_amp``, the mean of
``p1 - p2`` against the mean speed gives the load and the damping (hence the
oil) -- which a plain MLP must otherwise learn to compute from 256 samples.
:class:`SignalStats` hands them over directly: per signal (and for ``p1 - p2``)
over the window, the mean, standard deviation, minimum, maximum and last-minus-first,
plus the newest frame's samples and the applied set-points, concatenated and
passed through one linear layer with ReLU.

Used as ``policy_kwargs=dict(features_extractor_class=SignalStats,
features_extractor_kwargs=dict(n_samples=16))`` (the YAML names it by its
dotted path, see ``train.py``).
"""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class SignalStats(BaseFeaturesExtractor):
    """Window statistics of speed, pressures and command (module docstring)."""

    def __init__(self, observation_space: spaces.Box, n_samples: int = 16,
                 features_dim: int = 128):
        super().__init__(observation_space, features_dim)
        self.m = n_samples
        self.frame = 4 * n_samples + 2
        total = int(observation_space.shape[0])
        if total % self.frame:
            raise ValueError(f"observation of {total} values is not a stack of "
                             f"{self.frame}-value frames (n_samples={n_samples})")
        self.k = total // self.frame
        n_in = 5 * 5 + 4 * n_samples + 2
        self.net = torch.nn.Sequential(torch.nn.Linear(n_in, features_dim), torch.nn.ReLU())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        b = obs.shape[0]
        frames = obs.reshape(b, self.k, self.frame)
        sig = frames[:, :, :4 * self.m].reshape(b, self.k, 4, self.m)
        sig = sig.permute(0, 2, 1, 3).reshape(b, 4, self.k * self.m)  # (b, signal, time)
        dp = (sig[:, 1] - sig[:, 2]).unsqueeze(1)
        s = torch.cat([sig, dp], dim=1)
        stats = torch.cat([s.mean(-1), s.std(-1), s.amin(-1), s.amax(-1),
                           s[..., -1] - s[..., 0]], dim=1)
        newest = frames[:, -1, :]
        return self.net(torch.cat([stats, newest], dim=1))
