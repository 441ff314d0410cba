"""A features extractor that reads servo_env/ServoTuning-v1 observations as signals.

A stacked observation is ``frame_stack`` copies of ``[phi(m), p1(m), p2(m),
v_i(m), u_x0, u_p_r]`` (``servo_env.envs.interface.ObservationLayout``).  The condition a tuner must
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

from agents.baselines.identification import RIDGE as RIDGE_64
from agents.baselines.torque_balance import torque_balance
from servo_env.envs.interface import ALPHA, DEFAULT_DT_STAR, DEFAULT_N_SAMPLES, ObservationLayout

RIDGE = 1e-9  # of the torque balance's normal equations, in float32


class SignalStats(BaseFeaturesExtractor):
    """Window statistics of speed, pressures and command (module docstring).

    ``n_samples`` is the env's ``m`` (``EnvConfig.n_samples``); the frame size and the
    signals' places come from the env's ``ObservationLayout``.  ``extras``: values a
    wrapper appends to each frame (``agents.learning.residual``); they reach the layer
    with the newest frame.
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        n_samples: int = DEFAULT_N_SAMPLES,
        features_dim: int = 128,
        extras: int = 0,
    ):
        super().__init__(observation_space, features_dim)
        self.layout = ObservationLayout(n_samples)
        self.m = n_samples
        self.frame = self.layout.frame_size + extras
        total = int(observation_space.shape[0])
        if total % self.frame:
            raise ValueError(
                f"observation of {total} values is not a stack of "
                f"{self.frame}-value frames (n_samples={n_samples})"
            )
        self.k = total // self.frame
        n_in = 5 * 5 + 4 * n_samples + 2 + extras
        self.net = torch.nn.Sequential(torch.nn.Linear(n_in, features_dim), torch.nn.ReLU())

    def _signals(self, obs):
        """The frames ``(b, k, frame)`` and the four signals over the window ``(b, 4, k m)``.

        As observed: scaled.
        """
        b = obs.shape[0]
        frames = obs.reshape(b, self.k, self.frame)
        sig = frames[:, :, : 4 * self.m].reshape(b, self.k, 4, self.m)
        return frames, sig.permute(0, 2, 1, 3).reshape(b, 4, self.k * self.m)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The features: ``net`` of the window statistics and the newest frame.

        Statistics of the four signals and ``p1 - p2`` (module docstring).
        """
        frames, sig = self._signals(obs)
        dp = (sig[:, 1] - sig[:, 2]).unsqueeze(1)
        s = torch.cat([sig, dp], dim=1)
        stats = torch.cat(
            [s.mean(-1), s.std(-1), s.amin(-1), s.amax(-1), s[..., -1] - s[..., 0]], dim=1
        )
        newest = frames[:, -1, :]
        return self.net(torch.cat([stats, newest], dim=1))


class IdentifiedSignals(SignalStats):
    """:class:`SignalStats` plus the torque balance's least-squares identification.

    On the raw (env-scaled, not ``VecNormalize``-d) stacked observation it undoes the
    env's fixed scaling (``ObservationLayout.decode``) and fits, over the newest ``w``
    intervals of the window (``w m`` samples ``h = dt*/m`` apart) for each ``w`` of
    ``windows``, the torque balance (``agents.baselines.torque_balance``, the
    identification computer's own kernel), then appends per window ``gamma``, ``t_l``
    and the command's ``(max + min) / 2``, ``(max - min) / 2`` (offset and amplitude) to
    the window statistics; with ``ramp`` also ``gamma`` and the final ``t_l`` of the
    whole window's fit with a ramping load.  ``windows`` default: the whole window alone
    (``(k,)``, ``k`` the frame stack).  Short windows name a condition that has just
    jumped, which a whole window's fit averages with the one before: the network picks
    among them, as the restarting identifier drops its window after a detected jump.
    ``float64``: solve the least squares in float64 (ridge ``RIDGE_64``) and hand the
    estimates on in float32.  The normal equations are ill-conditioned in float32: there
    the estimates of ``gamma`` carry rounding errors of up to 2 % and those of ``t_l`` up
    to 4 %, noise the network then reads, and the least squares of an ONNX export (a
    different factorisation) disagree with torch's by as much.  Use with ``normalize``
    off.  ``dt_star`` (one control interval in ``t*``) and ``alpha`` default to the
    env's (``servo_env.envs.interface``).
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        n_samples: int = DEFAULT_N_SAMPLES,
        features_dim: int = 128,
        dt_star: float = DEFAULT_DT_STAR,
        alpha: float = ALPHA,
        extras: int = 0,
        windows: tuple[int, ...] | None = None,
        ramp: bool = False,
        float64: bool = False,
    ):
        super().__init__(observation_space, n_samples, features_dim, extras)
        self.h, self.alpha = dt_star / n_samples, alpha
        self.windows = tuple(int(w) for w in (windows or (self.k,)))
        if not all(1 <= w <= self.k for w in self.windows):
            raise ValueError(
                f"windows must each be in [1, {self.k}] (the frame stack); got {windows!r}"
            )
        self.ramp = bool(ramp)
        self.float64 = bool(float64)
        n_ident = 4 * len(self.windows) + (2 if self.ramp else 0)
        n_in = 5 * 5 + 4 * n_samples + 2 + extras + n_ident
        self.net = torch.nn.Sequential(torch.nn.Linear(n_in, features_dim), torch.nn.ReLU())

    def identify(self, obs: torch.Tensor) -> torch.Tensor:
        """The identified condition per observation, ``(b, 4 len(windows) (+ 2))``.

        ``(gamma, t_l, v_off, v_amp)`` of each window, then (``ramp``) the ramp fit's
        ``(gamma, t_l)``; physical units.
        """
        b = obs.shape[0]
        frames = obs.reshape(b, self.k, self.frame)
        phys = self.layout.decode(frames)  # each (b, k, m)
        phi, p1, p2, cmd = (phys[q].reshape(b, self.k * self.m) for q in ("phi", "p1", "p2", "cmd"))
        ridge = RIDGE
        if self.float64:
            phi, p1, p2, ridge = phi.double(), p1.double(), p2.double(), RIDGE_64
        out = []
        for w in self.windows:
            s = slice((self.k - w) * self.m, None)
            hi, lo = cmd[:, s].amax(-1), cmd[:, s].amin(-1)
            tb = torque_balance(phi[:, s], p1[:, s], p2[:, s], self.h, self.alpha, ridge)
            out += [tb["gamma"].to(cmd.dtype), tb["t_l"].to(cmd.dtype)]
            out += [0.5 * (hi + lo), 0.5 * (hi - lo)]
        if self.ramp:
            tb = torque_balance(phi, p1, p2, self.h, self.alpha, ridge, ramp=True)
            out += [tb["gamma"].to(cmd.dtype), tb["t_l"].to(cmd.dtype)]
        return torch.stack(out, dim=1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The features: ``net`` of the statistics, newest frame and identified condition.

        The identified ``gamma``, ``t_l``, ``v_off`` and ``v_amp`` are scaled to about
        [-1, 1] over the atlas's conditions: ``gamma``, ``10 t_l``, ``10 v_off - 1``,
        ``20 v_amp - 1``.
        """
        frames, sig = self._signals(obs)
        g = self.identify(obs)
        scale = [1.0, 10.0, 10.0, 20.0] * len(self.windows) + [1.0, 10.0] * self.ramp
        shift = [0.0, 0.0, -1.0, -1.0] * len(self.windows) + [0.0, 0.0] * self.ramp
        ident = g * g.new_tensor(scale) + g.new_tensor(shift)
        dp = (sig[:, 1] - sig[:, 2]).unsqueeze(1)
        s = torch.cat([sig, dp], dim=1)
        stats = torch.cat(
            [s.mean(-1), s.std(-1), s.amin(-1), s.amax(-1), s[..., -1] - s[..., 0]], dim=1
        )
        return self.net(torch.cat([stats, frames[:, -1, :], ident], dim=1))
