"""A features extractor that reads ServoTuning-v0 observations as signals.

A stacked observation is ``frame_stack`` copies of ``[phi(m), p1(m), p2(m),
v_i(m), u_x0, u_p_r]`` (``servo_env.envs.single``).  The condition a tuner must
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


class IdentifiedSignals(SignalStats):
    """:class:`SignalStats` plus the torque balance's least-squares identification.

    On the raw (env-scaled, not ``VecNormalize``-d) stacked observation it undoes the
    env's fixed scaling (``servo_env.envs.interface``) and fits, over the whole window of
    ``k m`` samples ``h = dt*/m`` apart, ``alpha (phi_j - phi_0) - int_0^j (p1 - p2) =
    c - gamma int_0^j phi - t_l t_j`` (``agents.baselines.identification``'s regression), then
    appends ``gamma``, ``t_l`` and the command's ``(max + min) / 2``, ``(max - min) / 2``
    (offset and amplitude) to the window statistics.  Use with ``normalize`` off.
    """

    def __init__(self, observation_space: spaces.Box, n_samples: int = 16,
                 features_dim: int = 128, dt_star: float = 13.87, alpha: float = 8.30):
        super().__init__(observation_space, n_samples, features_dim)
        from servo_env.envs.interface import (
            CMD_CENTRE,
            CMD_SCALE,
            P_CENTRE,
            P_SCALE,
            PHI_CENTRE,
            PHI_SCALE,
        )

        self.scale = ((PHI_CENTRE, PHI_SCALE), (P_CENTRE, P_SCALE), (P_CENTRE, P_SCALE),
                      (CMD_CENTRE, CMD_SCALE))
        self.h, self.alpha = dt_star / n_samples, alpha
        n_in = 5 * 5 + 4 * n_samples + 2 + 4
        self.net = torch.nn.Sequential(torch.nn.Linear(n_in, features_dim), torch.nn.ReLU())

    def _signals(self, obs):
        b = obs.shape[0]
        frames = obs.reshape(b, self.k, self.frame)
        sig = frames[:, :, :4 * self.m].reshape(b, self.k, 4, self.m)
        return frames, sig.permute(0, 2, 1, 3).reshape(b, 4, self.k * self.m)

    def identify(self, obs: torch.Tensor) -> torch.Tensor:
        """``(gamma, t_l, v_off, v_amp)`` per observation, in physical units."""
        _, sig = self._signals(obs)
        phys = torch.stack([sig[:, q] * s + c for q, (c, s) in enumerate(self.scale)], dim=1)
        phi, p1, p2, cmd = phys[:, 0], phys[:, 1], phys[:, 2], phys[:, 3]

        def cumtrapz(x):
            seg = 0.5 * self.h * (x[:, 1:] + x[:, :-1])
            return torch.cat([torch.zeros_like(x[:, :1]), torch.cumsum(seg, dim=1)], dim=1)

        t = torch.arange(phi.shape[1], dtype=obs.dtype, device=obs.device) * self.h
        y = self.alpha * (phi - phi[:, :1]) - cumtrapz(p1 - p2)
        a = torch.stack([torch.ones_like(phi), cumtrapz(phi), t.expand_as(phi)], dim=-1)
        ata = a.transpose(1, 2) @ a + 1e-9 * torch.eye(3, dtype=obs.dtype, device=obs.device)
        beta = torch.linalg.solve(ata, (a.transpose(1, 2) @ y.unsqueeze(-1))).squeeze(-1)
        return torch.stack([-beta[:, 1], -beta[:, 2], 0.5 * (cmd.amax(-1) + cmd.amin(-1)),
                            0.5 * (cmd.amax(-1) - cmd.amin(-1))], dim=1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        frames, sig = self._signals(obs)
        g = self.identify(obs)
        # Each estimate scaled to about [-1, 1] over the atlas's conditions.
        ident = torch.stack([g[:, 0], 10.0 * g[:, 1], 10.0 * g[:, 2] - 1.0,
                             20.0 * g[:, 3] - 1.0], dim=1)
        dp = (sig[:, 1] - sig[:, 2]).unsqueeze(1)
        s = torch.cat([sig, dp], dim=1)
        stats = torch.cat([s.mean(-1), s.std(-1), s.amin(-1), s.amax(-1),
                           s[..., -1] - s[..., 0]], dim=1)
        return self.net(torch.cat([stats, frames[:, -1, :], ident], dim=1))
