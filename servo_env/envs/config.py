"""The options of servo_env/ServoTuning-v1 (single and vector envs) and their validation.

:class:`EnvConfig` checks every field when it is made, so that an environment
never starts from a value it would later misread: numbers are real numbers (not
``bool``, not strings), pairs are pairs of two numbers, and the integrator
tolerances are ones the plant core can meet over the configured horizon.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from os import PathLike
from pathlib import Path
from typing import Any

import numba

from servo_env.common.checks import check_int, check_pair, check_real, is_real
from servo_env.envs.reward import RewardFunction, make_reward
from servo_env.envs.spread import PlantSpread, make_spread
from servo_env.model.params import OMEGA_H
from servo_env.model.sensors import SensorModel, make_sensors
from servo_env.scenarios.generators import ScenarioGenerator, make_generator
from servo_env.scenarios.scenario import WAVEFORMS, Scenario

# Integrator tolerances the plant core can meet (measured, tests/test_env_validation.py).
# The core's Dormand-Prince step has a floor hmin = 1e-12 max(1, t*) (model/integrator.py: a step
# must stay resolvable in the absolute time t*), while a square input's edge inside a
# step asks for a step of about 33 rtol.  So a run fails once t* passes about
# 3.3e13 rtol: measured at rtol 1e-10 after 241-428 steps of 0.1 s (t* 3,300-5,900),
# at 1e-9 after 2,422-2,462 (t* 33,600-34,200), square and two-step inputs, 16 envs,
# 2-3 seeds.  Below 1e-12 round-off alone fails the first step.
RTOL_MIN = 1e-10  # every input, any horizon up to the floor below
RTOL_PER_TSTAR = 5e-14  # rtol >= this * t* at the horizon's end (1.5x the measured limit)
ATOL_MIN = 1e-14  # ~100 ulp of a unit-scale state: a state resting at 0 must still pass
TOL_MAX = 1e-2  # beyond, the error control no longer resolves the resonance


def rtol_floor(horizon: int, control_interval: float) -> float:
    """The smallest ``rtol`` the core meets over ``horizon`` steps of ``control_interval`` s."""
    return max(RTOL_MIN, RTOL_PER_TSTAR * horizon * control_interval * OMEGA_H)


def check_initial_tuning(
    v: Any,
    x0_range: tuple[float, float],
    p_r_range: tuple[float, float],
    name: str = "initial_tuning",
) -> str | tuple[float, float]:
    """``"random"``, ``"nominal"`` or an ``(x0, p_r)`` pair of floats within the ranges."""
    if isinstance(v, str):
        if v in ("random", "nominal"):
            return v
        raise ValueError(f"{name} must be 'random', 'nominal' or an (x0, p_r) pair; got {v!r}")
    try:
        x, p = check_pair(name, v, what="(x0, p_r)")
    except ValueError:
        raise ValueError(
            f"{name} must be 'random', 'nominal' or an (x0, p_r) pair of finite numbers; got {v!r}"
        ) from None
    if not (x0_range[0] <= x <= x0_range[1] and p_r_range[0] <= p <= p_r_range[1]):
        raise ValueError(
            f"{name} must be an (x0, p_r) pair within x0_range "
            f"[{x0_range[0]:g}, {x0_range[1]:g}] and p_r_range "
            f"[{p_r_range[0]:g}, {p_r_range[1]:g}]; got {v!r}"
        )
    return (x, p)


def _check_scenarios(spec: Any, waveform: Any, frequency: Any) -> None:
    """The form of ``scenarios``, ``waveform`` and ``frequency`` (a file is read by the core)."""
    if waveform is not None:
        wf = (waveform,) if isinstance(waveform, str) else waveform
        if not (
            isinstance(wf, (tuple, list))
            and wf
            and all(isinstance(w, str) and w in WAVEFORMS for w in wf)
        ):
            raise ValueError(
                f"waveform must be None, one of {WAVEFORMS} or a non-empty tuple "
                f"of them; got {waveform!r}"
            )
    if frequency is not None and not is_real(frequency):
        check_pair("frequency (w*)", frequency)
    if isinstance(spec, (str, PathLike)) and not (
        isinstance(spec, str) and spec in ("random", "nominal")
    ):
        p = Path(spec)
        if not p.is_file():
            what = "a directory" if p.is_dir() else "not an existing file"
            raise ValueError(
                f"scenarios must be 'random', 'nominal', a ScenarioGenerator, a "
                f"list of Scenario or a scenario file; got {spec!r} ({what})"
            )
        if waveform is not None or frequency is not None:
            raise ValueError("waveform and frequency apply only to scenarios='random' or 'nominal'")
        return
    if isinstance(spec, (list, tuple)):
        bad = [i for i, s in enumerate(spec) if not isinstance(s, Scenario)]
        if not spec or bad:
            raise ValueError(
                f"scenarios must be a non-empty list of Scenario; item "
                f"{bad[0] if bad else 0} is not one"
            )
    elif not isinstance(spec, (str, ScenarioGenerator)):
        raise ValueError(
            f"scenarios must be 'random', 'nominal', a ScenarioGenerator, a list "
            f"of Scenario or a scenario file; got {spec!r}"
        )
    make_generator(spec, waveform=waveform, frequency=frequency)  # the ranges, the names


@dataclass(frozen=True)
class EnvConfig:
    """Options of servo_env/ServoTuning-v1 (single and vector); invalid values raise ``ValueError``.

    Numbers must be real numbers (``int``, ``float`` or numpy scalars; never ``bool``
    or strings); pairs are lists, tuples or 1-D arrays of exactly two numbers and
    are stored as tuples of floats.

    Attributes
    ----------
    control_interval : rig seconds per step, in (0, 1]; default 0.1 (``t*`` 13.87).
    n_samples : samples of speed, pressures and command per interval, in [1, 256];
        default 16 (every 6.25 ms, ``t*`` 0.87).
    horizon : scenario length in steps, in [1, 10**6]; default 200 (20 s of rig
        time).  Equal to the registered ``max_episode_steps``; a single env made by
        ``gym.make`` truncates at it, and past it (a vector env given a longer
        ``max_episode_steps``) the final condition holds.
    scenarios : the scenario generator: ``"random"`` (default,
        ``generators.RandomScenarios``), ``"nominal"`` (the same with the oil at
        45 degC), a ``ScenarioGenerator``, a non-empty list of ``Scenario`` or the
        path of a scenario file (a fixed set; a directory is refused).
    waveform : with ``"random"``/``"nominal"``: ``"sine"`` (default), ``"square"``,
        ``"two_step"`` or a tuple to draw from.
    frequency : with ``"random"``/``"nominal"``: input ``w*``, a number or a
        ``(min, max)`` pair drawn log-uniformly, within [0.001, 10] (``model.signals.W_MIN``,
        ``W_MAX``); default (0.2, 1.0).
    reward : ``"zone_margin"`` (default), ``"gain_subject_to_peak"`` or a
        ``reward.RewardFunction``.
    x0_range : ``(min, max)`` of the metering orifice ``x0``, ``0 < min < max``,
        within the atlas's; default (0.05, 1.5).
    p_r_range : ``(min, max)`` of the relief setting ``p_r``, ``0 <= min < max``,
        within the atlas's; default (0.0, 0.5).
    rate_limits : ``None`` (default) or ``(x0 per s, p_r per s)``, each in (0, inf]
        (``inf``: that set-point is not limited): the most a set-point moves in one
        second (a motorised needle valve and a relief valve cannot jump).
    sensors : ``None``/``"ideal"`` (default), ``"rig"``, a dict of
        ``sensors.SensorModel`` fields (numbers) or a ``sensors.SensorModel``.
    relief_sag : fractional sag of the relief setting under oscillating flow, in
        [0, 0.5); default 0 (the rig's was about 0.06).
    dcv_delay : DCV switching delay in s, in [0, 0.05]; default 0 (ideal switch;
        the rig's was 4-12 ms).  Matters only for commands that cross zero.
    initial_tuning : ``"random"`` (default: uniform in the action box),
        ``"nominal"`` (``x0`` 0.379, ``p_r`` 0.1) or an ``(x0, p_r)`` pair within
        ``x0_range`` and ``p_r_range``.
    observe_temperature : append the oil temperature to the observation (a
        ``bool``; default ``False``: the tuner must infer the drift from the response).
    cavitation : ``False`` (default): the thesis's equations, no pressure floor;
        ``True``: both chambers floored at vacuum (``model/equations.py``), scored by the
        atlas of that model (``servo_env/data/atlas_cavitation.npz`` by default).
    plant_spread : ``None`` (default: the plant is the model) or the valves'
        calibration errors drawn per episode from its seed (``envs.spread``):
        ``"rig"`` (``d_x0`` in [-0.1, 0.1], ``d_p_r`` in [-0.06, 0.06]), a dict of
        ``x0_calibration`` and ``p_r_calibration`` ``(lo, hi)`` ranges, each within
        [-0.5, 0.5], or a ``spread.PlantSpread``.  The plant and the reward see the
        true openings; the tuners' atlas is the model's.
    rtol, atol : integrator tolerances; defaults 1e-6 and 1e-8.  ``rtol`` in
        [``rtol_floor(horizon, control_interval)``, 1e-2], the floor being
        ``max(1e-10, 5e-14 t*_end)`` with ``t*_end = horizon control_interval
        omega_h`` (1.4e-10 for the default 200 steps of 0.1 s; 7e-7 for 10**6 such
        steps), because the integrator's smallest step grows with the absolute time
        ``t*`` and a square input's edge asks for a step proportional to ``rtol``: a
        tighter ``rtol`` fails with ``integrator.IntegrationError`` partway through the
        episode (measured: at ``t*`` of about 3.3e13 ``rtol``).  ``atol`` in
        [1e-14, 1e-2] (about 100 ulp of the unit-scale state: a component resting
        at zero must still be able to pass).  An episode run past the horizon can
        still reach the floor; that step then raises and changes nothing.
    num_threads : numba threads the plant core may use for this batch, an integer in
        [1, ``numba.config.NUMBA_NUM_THREADS``] or ``None`` (whatever
        ``numba.get_num_threads()`` says at each step).  Default 1: numba's OpenMP
        layer stalls when a core is busy, which is the usual case in training, where
        the policy's torch threads share the cores; a wide batch on otherwise idle
        cores gains up to the core count from ``num_threads=None`` (``bench/``).
    """

    control_interval: float = 0.1
    n_samples: int = 16
    horizon: int = 200
    scenarios: str | PathLike[str] | ScenarioGenerator | Sequence[Scenario] = "random"
    waveform: str | Sequence[str] | None = None
    frequency: float | tuple[float, float] | None = None
    reward: str | RewardFunction = "zone_margin"
    x0_range: tuple[float, float] = (0.05, 1.5)
    p_r_range: tuple[float, float] = (0.0, 0.5)
    rate_limits: tuple[float, float] | None = None
    sensors: str | dict[str, float] | SensorModel | None = None
    relief_sag: float = 0.0
    dcv_delay: float = 0.0
    initial_tuning: str | tuple[float, float] = "random"
    observe_temperature: bool = False
    cavitation: bool = False
    plant_spread: bool | str | dict[str, tuple[float, float]] | PlantSpread | None = None
    rtol: float = 1e-6
    atol: float = 1e-8
    num_threads: int | None = 1

    def __post_init__(self) -> None:
        """Validate every option (``ValueError``) and store the canonical forms."""

        # Canonical forms are stored (pairs as float tuples), so every reader sees one type.
        def put(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        dt = check_real("control_interval", self.control_interval, 0.0, 1.0, lo_open=True)
        check_int("n_samples", self.n_samples, 1, 256)
        horizon = check_int("horizon", self.horizon, 1, 10**6)
        lo = rtol_floor(horizon, dt)
        if not (is_real(self.rtol) and lo <= self.rtol <= TOL_MAX):
            raise ValueError(
                f"rtol must be a number in [{lo:.3g}, {TOL_MAX:g}] for horizon "
                f"{horizon} x control_interval {dt:g} s (the integrator cannot "
                f"meet a tighter one over the episode; EnvConfig docstring); "
                f"got {self.rtol!r}"
            )
        check_real("atol", self.atol, ATOL_MIN, TOL_MAX)
        check_real("relief_sag", self.relief_sag, 0.0, 0.5, hi_open=True)
        check_real("dcv_delay", self.dcv_delay, 0.0, 0.05)
        xa, xb = check_pair("x0_range", self.x0_range)
        if not 0 < xa < xb:
            raise ValueError(
                f"x0_range must be a (min, max) pair with 0 < min < max; got {self.x0_range!r}"
            )
        pa, pb = check_pair("p_r_range", self.p_r_range)
        if not 0 <= pa < pb:
            raise ValueError(
                f"p_r_range must be a (min, max) pair with 0 <= min < max; got {self.p_r_range!r}"
            )
        put("x0_range", (xa, xb))
        put("p_r_range", (pa, pb))
        if self.rate_limits is not None:
            what = "(x0 per s, p_r per s)"
            rx, rp = check_pair("rate_limits", self.rate_limits, allow_inf=True, what=what)
            if not (rx > 0 and rp > 0):
                raise ValueError(
                    f"rate_limits must be None or {what}, each in (0, inf]; "
                    f"got {self.rate_limits!r}"
                )
            put("rate_limits", (rx, rp))
        for name in ("observe_temperature", "cavitation"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool; got {getattr(self, name)!r}")
        it = check_initial_tuning(self.initial_tuning, (xa, xb), (pa, pb))
        put("initial_tuning", it)
        if self.num_threads is not None:
            check_int("num_threads", self.num_threads, 1, numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # set at import
        self._check_reward()
        if isinstance(self.sensors, dict):
            for k, v in self.sensors.items():
                if not is_real(v):
                    raise ValueError(f"sensors.{k} must be a number; got {v!r}")
        make_sensors(self.sensors)
        make_spread(self.plant_spread)
        _check_scenarios(self.scenarios, self.waveform, self.frequency)
        if self.frequency is not None and not is_real(self.frequency):
            put("frequency", check_pair("frequency (w*)", self.frequency))
        if isinstance(self.waveform, list):
            put("waveform", tuple(self.waveform))

    def _check_reward(self) -> None:
        """Refuse a ``reward`` this env cannot make (``ValueError``)."""
        make_reward(self.reward)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The options' names, in field order."""
        return tuple(f.name for f in fields(cls))
