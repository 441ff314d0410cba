"""The env's interface, defined once: what a tuner sends, sees and is paid.

Every agent reads the env through this module (``agents.*`` hold no copy of it):

* :class:`ActionMap` -- action ``u`` in ``[-1, 1]^2`` <-> set-points ``(x0, p_r)``:
  ``x0 = exp(l_0 + (u_0 + 1)/2 (l_1 - l_0))`` with ``l = log(x0_range)`` (log-uniform),
  ``p_r = a + (u_1 + 1)/2 (b - a)`` with ``(a, b) = p_r_range`` (linear); the relief
  valve's sag: under oscillating flow (``v_amp > 0``) the valve opens at
  ``(1 - relief_sag) p_r``.
* :class:`ObservationLayout` -- the observation ``[phi(m), p1(m), p2(m), v_i(m), u_x0,
  u_p_r(, T)]``, each element ``(value - centre) / scale`` with the constants below,
  clipped to ``[-OBS_BOUND, OBS_BOUND]``; ``frame_size = 4 m + 2 (+ 1)``.
* :class:`EnvInterface` -- the two maps, the env's reward object
  (``servo_env.envs.reward``: its parameters are its attributes), the atlas that
  scores the env, its config and ``dt* = omega_h * control_interval``;
  :func:`interface_of` finds it on any ServoTuning env, wrapped or not.
* the rig constants agents need (``RIG``, ``OMEGA_H``, ``NOMINAL_TUNING``) and the
  info keys (:func:`info_dicts`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from servo_env.atlas.atlas import Atlas
from servo_env.common.arrays import ArrayOrTensor, namespace
from servo_env.envs.config import EnvConfig
from servo_env.envs.reward import RewardFunction
from servo_env.model.oil import T_NOMINAL
from servo_env.model.params import OMEGA_H, PlantParams, RigParams

RIG = RigParams()
NOMINAL_TUNING = (0.379, 0.1)  # the thesis's "desirable" tuning: 5 turns, 100 psi
ALPHA = float(PlantParams().alpha)  # the motor's inertia factor (the oil does not move it)
DEFAULT_DT_STAR = OMEGA_H * EnvConfig().control_interval  # t* of one default interval
DEFAULT_N_SAMPLES = EnvConfig().n_samples

# Observation normalisation: element = (value - centre) / scale.
PHI_CENTRE, PHI_SCALE = 0.25, 0.25  # speed phi in [0, 0.5] -> [-1, 1]
P_CENTRE, P_SCALE = 0.5, 0.5  # pressure p in [0, 1] -> [-1, 1]
CMD_CENTRE, CMD_SCALE = 0.2, 0.25  # command i in [-0.05, 0.45] -> [-1, 1]
T_SCALE = 15.0  # temperature (T - 45) / 15: 30-60 degC -> [-1, 1]
OBS_BOUND = 10.0  # observations are clipped to [-10, 10] (never reached by default)


@dataclass(frozen=True)
class ActionMap:
    """Action coordinates ``u`` <-> set-points ``(x0, p_r)`` (module docstring for the map).

    The arithmetic works on numpy arrays and on torch tensors alike (:meth:`log_x0`,
    :meth:`p_r`, :meth:`sag_factor`, :meth:`travel`), so a differentiable objective
    maps actions and prices travel as the env does.
    """

    x0_range: tuple[float, float]
    p_r_range: tuple[float, float]
    relief_sag: float = 0.0

    @classmethod
    def from_config(cls, cfg: EnvConfig) -> ActionMap:
        """The map of an env's :class:`EnvConfig`."""
        return cls(
            (float(cfg.x0_range[0]), float(cfg.x0_range[1])),
            (float(cfg.p_r_range[0]), float(cfg.p_r_range[1])),
            float(cfg.relief_sag),
        )

    @property
    def log_x0_range(self) -> tuple[float, float]:
        """``(log x0_min, log x0_max)``."""
        return math.log(self.x0_range[0]), math.log(self.x0_range[1])

    def log_x0(self, u: ArrayOrTensor) -> ArrayOrTensor:
        """``log x0`` of action coordinate ``u`` (numpy or torch)."""
        lo, hi = self.log_x0_range
        return lo + 0.5 * (u + 1.0) * (hi - lo)

    def x0(self, u: ArrayLike) -> np.ndarray:
        """``x0`` of action coordinate ``u`` (log-uniform on ``x0_range``)."""
        return np.exp(self.log_x0(np.asarray(u)))

    def p_r(self, u: ArrayOrTensor) -> ArrayOrTensor:
        """``p_r`` (the dial) of action coordinate ``u`` (linear on ``p_r_range``)."""
        lo, hi = self.p_r_range
        return lo + 0.5 * (u + 1.0) * (hi - lo)

    def sag_factor(self, v_amp: ArrayOrTensor) -> ArrayOrTensor:
        """What the relief valve opens at, per unit of its dial (numpy or torch).

        ``1 - relief_sag`` under oscillating flow (``v_amp > 0``), else 1; a torch
        ``v_amp`` gives a tensor of its dtype.
        """
        xp = namespace(v_amp)
        if xp is np:
            return np.where(np.asarray(v_amp) > 0.0, 1.0 - self.relief_sag, 1.0)
        # torch.where of two Python floats would be of torch's default dtype.
        one = xp.ones_like(v_amp)
        return xp.where(v_amp > 0.0, (1.0 - self.relief_sag) * one, one)

    def coordinates(self, x0: ArrayLike, p_r: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(u_x0, u_p_r)`` of set-points ``(x0, p_r)`` (the dial), not clipped."""
        lo, hi = self.log_x0_range
        ux = 2.0 * (np.log(x0) - lo) / (hi - lo) - 1.0
        up = (
            2.0 * (np.asarray(p_r) - self.p_r_range[0]) / (self.p_r_range[1] - self.p_r_range[0])
            - 1.0
        )
        return ux, up

    def reach(
        self,
        ac: np.ndarray,
        x0_old: np.ndarray,
        p_r_old: np.ndarray,
        limits: tuple[float, float] | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The set-points ``(x0, p_r, u)`` one step of actions ``ac`` ``(n, 2)`` reaches.

        ``ac`` is already clipped to the box.  Without ``limits`` the set-points are the
        actions' own; with ``limits = (r_x0, r_p_r)`` (per step, set-point units, the
        dial for ``p_r``) each moves at most its limit towards the action's::

            x0 = x0_old + clip(x0(ac_0) - x0_old, -r_x0, r_x0)

        so the reachable set of one step is the box ``|x0 - x0_old| <= r_x0``,
        ``|p_r - p_r_old| <= r_p_r`` within the ranges.
        """
        if limits is None:
            return self.x0(ac[:, 0]), self.p_r(ac[:, 1]), ac
        x0_new = x0_old + np.clip(self.x0(ac[:, 0]) - x0_old, -limits[0], limits[0])
        p_r_new = p_r_old + np.clip(self.p_r(ac[:, 1]) - p_r_old, -limits[1], limits[1])
        return x0_new, p_r_new, np.stack(self.coordinates(x0_new, p_r_new), axis=1)

    @staticmethod
    def travel(u_new: ArrayOrTensor, u_old: ArrayOrTensor) -> ArrayOrTensor:
        """Set-point travel of a step, ``(|du_x0| + |du_p_r|) / 2`` in action units.

        ``(n, 2)`` set-points in, ``(n,)`` out; numpy or torch (``abs`` and
        ``sum(axis=...)`` are both's).
        """
        return 0.5 * abs(u_new - u_old).sum(axis=1)

    def action(
        self,
        x0: ArrayLike,
        p_r: ArrayLike,
        effective: bool = True,
        calibration: ArrayLike | None = None,
    ) -> np.ndarray:
        """The action ``(..., 2)`` (float32, clipped to the box) that sets ``(x0, p_r)``.

        ``effective=True`` (the default): ``p_r`` is the pressure the valve should open
        at, as the atlas's best tunings are, so the dial is set to ``p_r / (1 - sag)``;
        ``effective=False`` sets the dial to ``p_r`` (the thesis's fixed 100 psi).
        ``calibration`` ``(..., 2)``: the valves' factors ``1 + d`` of a plant spread
        (``envs.spread``), known to a privileged tuner: ``(x0, p_r)`` are then the true
        openings, and the dials are set to ``x0 / (1 + d_x0)`` and ``p_r / (1 + d_p_r)``.
        """
        if effective:
            p_r = np.asarray(p_r) / (1.0 - self.relief_sag)
        if calibration is not None:
            k = np.asarray(calibration, float)
            x0, p_r = np.asarray(x0) / k[..., 0], np.asarray(p_r) / k[..., 1]
        ux, up = self.coordinates(x0, p_r)
        return np.clip(np.stack([ux, up], axis=-1), -1.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class ObservationLayout:
    """Where each signal sits in an observation (module docstring), and its scaling.

    ``n_samples`` ``m`` per signal per interval; ``observe_temperature`` appends the
    oil temperature.  :meth:`decode` works on numpy arrays and torch tensors, on one
    frame ``(..., frame_size)``.
    """

    n_samples: int
    observe_temperature: bool = False

    @classmethod
    def from_config(cls, cfg: EnvConfig) -> ObservationLayout:
        """The layout of an env's :class:`EnvConfig`."""
        return cls(int(cfg.n_samples), bool(cfg.observe_temperature))

    @property
    def frame_size(self) -> int:
        """Elements of one observation: ``4 m + 2``, plus one with the temperature."""
        return 4 * self.n_samples + 2 + (1 if self.observe_temperature else 0)

    def signal(self, q: int) -> slice:
        """Slice of signal ``q`` (0 speed, 1 ``p1``, 2 ``p2``, 3 command) in a frame."""
        m = self.n_samples
        return slice(q * m, (q + 1) * m)

    @property
    def setpoints(self) -> slice:
        """Slice of the applied set-points ``(u_x0, u_p_r)``."""
        m = self.n_samples
        return slice(4 * m, 4 * m + 2)

    def encode(
        self,
        readings: np.ndarray,
        cmd: np.ndarray,
        u: np.ndarray,
        temperature: np.ndarray,
        out: np.ndarray,
    ) -> np.ndarray:
        """Write observations into ``out`` ``(n, frame_size)`` float32 and return it.

        ``readings`` ``(n, m, 3)``: speed, ``p1``, ``p2`` as sensed; ``cmd`` ``(n, m)``;
        ``u`` ``(n, 2)`` the applied set-points; ``temperature`` ``(n,)`` (used only with
        ``observe_temperature``).
        """
        m = self.n_samples
        out[:, 0:m] = (readings[:, :, 0] - PHI_CENTRE) / PHI_SCALE
        out[:, m : 2 * m] = (readings[:, :, 1] - P_CENTRE) / P_SCALE
        out[:, 2 * m : 3 * m] = (readings[:, :, 2] - P_CENTRE) / P_SCALE
        out[:, 3 * m : 4 * m] = (cmd - CMD_CENTRE) / CMD_SCALE
        out[:, 4 * m] = u[:, 0]
        out[:, 4 * m + 1] = u[:, 1]
        if self.observe_temperature:
            out[:, 4 * m + 2] = (temperature - T_NOMINAL) / T_SCALE
        np.clip(out, -OBS_BOUND, OBS_BOUND, out=out)
        return out

    def decode(self, obs: ArrayOrTensor) -> dict[str, ArrayOrTensor]:
        """Physical signals of frames ``obs`` ``(..., frame_size)`` (numpy or torch).

        ``phi``, ``p1``, ``p2``, ``cmd`` ``(..., m)`` and the set-points ``u`` ``(..., 2)``.
        """
        out = {
            name: obs[..., self.signal(q)] * scale + centre
            for q, (name, centre, scale) in enumerate(
                (
                    ("phi", PHI_CENTRE, PHI_SCALE),
                    ("p1", P_CENTRE, P_SCALE),
                    ("p2", P_CENTRE, P_SCALE),
                    ("cmd", CMD_CENTRE, CMD_SCALE),
                )
            )
        }
        out["u"] = obs[..., self.setpoints]
        return out


@dataclass(frozen=True)
class ControlInterface:
    """What a tuner of any servo_env task knows: config, action map, observation layout.

    The part ServoTuning's :class:`EnvInterface` and ServoTracking's
    ``envs.tracking.core.TrackingInterface`` share; each adds the reward it pays.
    """

    config: EnvConfig
    actions: ActionMap
    observations: ObservationLayout

    @property
    def dt_star(self) -> float:
        """One control interval in ``t*``."""
        return OMEGA_H * self.config.control_interval

    @property
    def step_limits(self) -> tuple[float, float] | None:
        """The rate limits as the most each set-point moves in one step, or ``None``.

        ``(x0 per s, p_r per s) * control_interval`` (:meth:`ActionMap.reach`).
        """
        r = self.config.rate_limits
        if r is None:
            return None
        dt = self.config.control_interval
        return (float(r[0]) * dt, float(r[1]) * dt)


@dataclass(frozen=True)
class EnvInterface(ControlInterface):
    """Everything a tuner may know of a ServoTuning env without looking inside it.

    The :class:`ControlInterface`, the env's reward object and the atlas that scores
    it (module docstring).
    """

    reward: RewardFunction
    atlas: Atlas


def layers(env: Any) -> Iterator[Any]:
    """Each layer of a wrapped env, outermost first, with its ``unwrapped`` beside it.

    SB3's wrappers are followed through ``venv``, Gymnasium's through ``unwrapped``.
    """
    seen = env
    while seen is not None:
        yield seen
        inner = getattr(seen, "unwrapped", None)
        if inner is not None and inner is not seen:
            yield inner
        seen = getattr(seen, "venv", None)


def interface_of(env: Any) -> EnvInterface:
    """The :class:`EnvInterface` of a ServoTuning env, however it is made or wrapped.

    Single or vector (Gymnasium's or SB3's), bare or wrapped (:func:`layers`).
    """
    for obj in layers(env):
        v = getattr(obj, "interface", None)
        if isinstance(v, EnvInterface):
            return v
    raise ValueError(
        f"env must be a ServoTuning env or vector env, wrapped or not; got "
        f"{type(env).__name__} (no EnvInterface found)"
    )


INFO_CONDITION = ("v_off", "v_amp", "t_l", "temperature")
INFO_TUNING = ("x0", "p_r", "p_r_effective")
INFO_PLANT = ("x0_calibration", "p_r_calibration")  # with a plant spread only


def info_groups(info: dict[str, Any]) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """The nested groups of a core's info, ``(name, keys)``.

    ``condition``, ``tuning`` and, with a plant spread (``envs.spread``), ``plant``: the
    episode's valve calibration factors.
    """
    groups = (("condition", INFO_CONDITION), ("tuning", INFO_TUNING))
    return (*groups, ("plant", INFO_PLANT)) if INFO_PLANT[0] in info else groups


def flat_keys(info: dict[str, Any]) -> list[str]:
    """The keys of a core's info that stay flat: all but the groups' (:func:`info_groups`).

    In the info's own order.  ServoTuning's: ``in_zone``, ``gain_advantage_db``,
    ``peak_margin_db``, ``zone_margin_db``, ``travel``, ``action_clipped``,
    ``n_clipped``, ``time``, ``step``; ServoTracking has its tracking entries in place
    of the four zone ones (``envs.tracking.core``).
    """
    nested = {k for _, keys in info_groups(info) for k in keys}
    return [k for k in info if k not in nested]


def info_conditions(infos: Iterable[dict[str, Any]]) -> np.ndarray:
    """The true conditions ``(n, 4)`` of per-env info dicts, in :data:`INFO_CONDITION`'s order."""
    return np.array([[i["condition"][k] for k in INFO_CONDITION] for i in infos])


def info_calibrations(infos: Iterable[dict[str, Any]]) -> np.ndarray | None:
    """The valves' calibration factors ``(n, 2)`` of per-env info dicts, or ``None``.

    ``None`` when the env has no plant spread (the valves are their dials).
    """
    infos = list(infos)
    if not infos or "plant" not in infos[0]:
        return None
    return np.array([[i["plant"][k] for k in INFO_PLANT] for i in infos])


def info_dicts(info: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """Per-environment info dicts from the core's info arrays.

    Keys: those of :func:`flat_keys` (``action_clipped``: components clipped this
    step; ``n_clipped``: this episode; ``time`` in s), and two dicts:
    ``condition`` (``v_off``, ``v_amp``, ``t_l``, ``temperature``) and ``tuning``
    (``x0``, ``p_r``, ``p_r_effective``); with a plant spread a third, ``plant``
    (``x0_calibration``, ``p_r_calibration``).
    """
    cols = {k: np.asarray(v).tolist() for k, v in info.items()}
    n = len(cols["step"])
    flat = flat_keys(info)
    groups = info_groups(info)
    return [
        {
            **{k: cols[k][b] for k in flat},
            **{name: {k: cols[k][b] for k in keys} for name, keys in groups},
        }
        for b in range(n)
    ]
