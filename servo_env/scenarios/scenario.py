"""Scenarios: what the input, the load and the oil do during one tuning episode.

A :class:`Scenario` is a schedule in rig time ``t`` (seconds, ``t = 0`` at the first
observation) of the *condition* the tuner must keep the new configuration in its
operating zone for:

* ``v_off``, ``v_amp`` -- offset and amplitude of the servovalve command
  ``v_i = v_off + v_amp s(t)``;
* ``t_l`` -- the load-torque factor;
* ``temperature`` -- the oil temperature (degC), which moves ``gamma``, ``c_im`` and
  ``c_em`` through ``oil.params_at_temperature`` (``docs/model.md``, "Parameter drift");

and of the waveform ``s`` (``waveform``, frequency ``w`` in ``w* = omega_r/omega_h``,
``phase``).

**Piecewise-linear with jumps.**  ``v_off``, ``v_amp`` and ``t_l`` share segment start
times ``times`` (``times[0] = 0``); on segment ``k`` a channel is
``value[k] + rate[k] (t - times[k])``.  A jump is a start value that differs from
where the previous segment ended, a ramp a non-zero rate.  The temperature is
continuous: linear between knots ``(temp_times, temp_values)``.  Before ``t = 0``
and after ``duration`` every channel holds (rates zero), so an episode that runs
past its scenario keeps the last condition.

**Waveforms** (``s`` is zero-mean with unit amplitude):

* ``"sine"``: ``s = sin(w* t* + phase)``, the thesis's frequency-response input;
* ``"square"``: ``s = sign(sin(w* t* + phase))``, the chapter-4 square input;
* ``"two_step"``: the chapter-4 step test between two levels: the command holds
  ``v_off + v_amp`` and ``v_off - v_amp`` alternately for ``hold`` seconds each,
  ``s = sign(sin(pi t / hold + phase))`` evaluated once per control interval (so
  the steps land on interval boundaries; ``w`` is unused).

Generators of scenarios live in ``scenarios.generators``, the file format in
``scenarios.file``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from servo_env.common.checks import is_real
from servo_env.model.oil import T_NOMINAL, T_RANGE
from servo_env.model.signals import W_MAX

SCENARIO_FORMAT = 1
WAVEFORMS = ("sine", "square", "two_step")
SCHEDULE_FIELDS = (
    "times",
    "v_off",
    "v_off_rate",
    "v_amp",
    "v_amp_rate",
    "t_l",
    "t_l_rate",
    "temp_times",
    "temp_values",
)
SCALAR_FIELDS = ("duration", "w", "phase", "hold")
CHANNELS = ("v_off", "v_amp", "ratio", "t_l", "temperature")  # ratio = v_amp / v_off


def _floats(name: str, v: Any) -> tuple[float, ...]:
    """A schedule field as a tuple of floats: a number, or a sequence or 1-D array of them."""
    if isinstance(v, np.ndarray) and v.ndim <= 1 and v.dtype.kind in "fiu":
        return tuple(np.atleast_1d(v).astype(float).tolist())  # the generators' path
    if is_real(v):
        return (float(v),)
    if isinstance(v, (list, tuple)) and all(is_real(x) for x in v):
        return tuple(float(x) for x in v)
    raise ValueError(f"scenario {name} must be a number or a list of numbers; got {v!r}")


@dataclass(frozen=True)
class Scenario:
    """One episode's schedule of input, load and oil temperature (module docstring).

    Attributes
    ----------
    duration : length in seconds of rig time, > 0.
    times : segment start times (s), strictly increasing, ``times[0] == 0``, all
        ``< duration``.
    v_off, v_amp, t_l : each channel's value at the start of each segment.
    v_off_rate, v_amp_rate, t_l_rate : each channel's slope on each segment (per s).
    temp_times, temp_values : temperature knots (s, degC), ``temp_times[0] == 0``,
        strictly increasing; linear in between, held outside.
    waveform : ``"sine"``, ``"square"`` or ``"two_step"``.
    w : input frequency ``w*`` (rad per unit ``t*``; ``w* = 1`` is 22.07 Hz), in
        ``(0, W_MAX]`` (``model.signals.W_MAX`` = 10).
    phase : input phase (rad).
    hold : level duration of ``"two_step"`` (s), > 0.
    name : free label.

    Valid values (``ValueError`` otherwise, naming the field): ``v_amp >= 0``,
    ``|v_off| + v_amp <= 1.5`` (servovalve rating + 50 %), ``0 <= t_l < 1`` and the
    temperature in ``oil.T_RANGE``, all checked at every knot (the channels are
    linear in between, so that bounds the whole schedule).
    """

    # The schedules are stored as tuples of floats; __post_init__ also takes a number, a
    # list or a 1-D array for each (the generators pass arrays).
    duration: float
    times: tuple[float, ...]
    v_off: tuple[float, ...]
    v_off_rate: tuple[float, ...]
    v_amp: tuple[float, ...]
    v_amp_rate: tuple[float, ...]
    t_l: tuple[float, ...]
    t_l_rate: tuple[float, ...]
    temp_times: tuple[float, ...]
    temp_values: tuple[float, ...]
    waveform: str = "sine"
    w: float = 0.5
    phase: float = 0.0
    hold: float = 0.5
    name: str = ""
    # The schedules as arrays, for the vectorised evaluation; set by __post_init__.
    _arr: dict[str, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Store the fields as floats (``ValueError`` if not numbers or strings) and validate."""
        for name in SCHEDULE_FIELDS:
            object.__setattr__(self, name, _floats(name, getattr(self, name)))
        for name in SCALAR_FIELDS:
            v = getattr(self, name)
            if not is_real(v):
                raise ValueError(f"scenario {name} must be a number; got {v!r}")
            object.__setattr__(self, name, float(v))
        for name in ("waveform", "name"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"scenario {name} must be a string; got {getattr(self, name)!r}")
        self.validate()
        arr = {k: np.asarray(getattr(self, k)) for k in SCHEDULE_FIELDS}
        object.__setattr__(self, "_arr", arr)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field and its valid range."""

        # Plain Python over the (short) tuples: an env draws a scenario at every reset,
        # and numpy's per-call overhead dominates on arrays of a few elements.
        def finite(name: str, v: float | tuple[float, ...]) -> None:
            if not all(math.isfinite(x) for x in (v if isinstance(v, tuple) else (v,))):
                raise ValueError(f"scenario {name} must be finite; got {v!r}")

        for name in (*SCALAR_FIELDS, *SCHEDULE_FIELDS):
            finite(name, getattr(self, name))
        if not self.duration > 0:
            raise ValueError(f"scenario duration must be in (0, inf) s; got {self.duration}")
        times = self.times
        n = len(times)
        if n < 1 or times[0] != 0.0:
            raise ValueError("scenario times must start at 0")
        if any(b - a <= 0 for a, b in pairwise(times)) or times[-1] >= self.duration:
            raise ValueError("scenario times must be strictly increasing and < duration")
        for name in ("v_off", "v_off_rate", "v_amp", "v_amp_rate", "t_l", "t_l_rate"):
            if len(getattr(self, name)) != n:
                raise ValueError(
                    f"scenario {name} must have one entry per segment ({n}); "
                    f"got {len(getattr(self, name))}"
                )
        tt = self.temp_times
        if len(tt) < 1 or len(tt) != len(self.temp_values):
            raise ValueError(
                "scenario temp_times and temp_values must be non-empty and of equal length"
            )
        if tt[0] != 0.0 or any(b - a <= 0 for a, b in pairwise(tt)):
            raise ValueError("scenario temp_times must start at 0 and increase strictly")
        if self.waveform not in WAVEFORMS:
            raise ValueError(f"scenario waveform must be one of {WAVEFORMS}; got {self.waveform!r}")
        if not 0 < self.w <= W_MAX:
            raise ValueError(
                f"scenario w must be in (0, {W_MAX:g}] (w* = omega / omega_h); got {self.w}"
            )
        if not self.hold > 0:
            raise ValueError(f"scenario hold must be in (0, inf) s; got {self.hold}")
        seg = [e - t for e, t in zip((*times[1:], self.duration), times, strict=True)]

        # each channel at the start and at the end of every segment
        def knots(name: str) -> tuple[float, ...]:
            v = getattr(self, name)
            return (
                *v,
                *(x + r * g for x, r, g in zip(v, getattr(self, name + "_rate"), seg, strict=True)),
            )

        off, amp, tl = knots("v_off"), knots("v_amp"), knots("t_l")
        if min(amp) < 0:
            raise ValueError(f"scenario v_amp must be in [0, 1.5]; got {min(amp):g}")
        worst = max(abs(o) + a for o, a in zip(off, amp, strict=True))
        if worst > 1.5 + 1e-12:
            raise ValueError(
                "scenario |v_off| + v_amp must be in [0, 1.5] "
                f"(servovalve rating + 50 %); got {worst:g}"
            )
        bad = [x for x in tl if not 0 <= x < 1]
        if bad:
            raise ValueError(f"scenario t_l must be in [0, 1); got {bad[0]:g}")
        bad = [x for x in self.temp_values if not T_RANGE[0] <= x <= T_RANGE[1]]
        if bad:
            raise ValueError(
                f"scenario temperature must be in [{T_RANGE[0]:g}, {T_RANGE[1]:g}] "
                f"degC; got {bad[0]:g}"
            )

    # ------------------------------------------------------------------ evaluation
    def values(self, t: ArrayLike) -> dict[str, np.ndarray]:
        """``v_off``, ``v_amp``, ``t_l`` and ``temperature`` at times ``t`` (s, array)."""
        a = self._arr
        tc = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        k = np.searchsorted(a["times"], tc, side="right") - 1
        dt = tc - a["times"][k]
        return {
            "v_off": a["v_off"][k] + a["v_off_rate"][k] * dt,
            "v_amp": a["v_amp"][k] + a["v_amp_rate"][k] * dt,
            "t_l": a["t_l"][k] + a["t_l_rate"][k] * dt,
            "temperature": np.interp(tc, a["temp_times"], a["temp_values"]),
        }

    def rates(self, t: ArrayLike) -> dict[str, np.ndarray]:
        """Slopes (per s) of ``v_off`` and ``v_amp`` on the segment holding ``t``; 0 outside."""
        a = self._arr
        t = np.asarray(t, dtype=float)
        k = np.searchsorted(a["times"], np.clip(t, 0.0, self.duration), side="right") - 1
        inside = (t >= 0.0) & (t < self.duration)
        return {
            "v_off": np.where(inside, a["v_off_rate"][k], 0.0),
            "v_amp": np.where(inside, a["v_amp_rate"][k], 0.0),
        }

    def envelope(self) -> dict[str, tuple[float, float]]:
        """``(min, max)`` of each channel over the whole schedule."""
        ends = np.append(self._arr["times"][1:], self.duration)
        seg = ends - self._arr["times"]
        out = {}
        ends_of = {}
        for name in ("v_off", "v_amp", "t_l"):
            v = self._arr[name]
            both = np.concatenate([v, v + self._arr[name + "_rate"] * seg])
            ends_of[name] = both
            out[name] = (float(both.min()), float(both.max()))
        # v_amp / v_off of two linear functions is monotone on each segment: its
        # extremes are at the segment ends.
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(ends_of["v_off"] > 0, ends_of["v_amp"] / ends_of["v_off"], np.inf)
        out["ratio"] = (float(r.min()), float(r.max()))
        out["temperature"] = (float(min(self.temp_values)), float(max(self.temp_values)))
        return out

    # ------------------------------------------------------------------ construction / IO
    @classmethod
    def constant(
        cls,
        v_off: float = 0.15,
        v_amp: float = 0.1,
        t_l: float = 0.058,
        temperature: float = T_NOMINAL,
        *,
        duration: float = 20.0,
        waveform: str = "sine",
        w: float = 0.5,
        phase: float = 0.0,
        hold: float = 0.5,
        name: str = "",
    ) -> Scenario:
        """A scenario holding one condition (the thesis's ``0.15 + 0.1 sin`` by default)."""
        return cls(
            duration=duration,
            times=(0.0,),
            v_off=(v_off,),
            v_off_rate=(0.0,),
            v_amp=(v_amp,),
            v_amp_rate=(0.0,),
            t_l=(t_l,),
            t_l_rate=(0.0,),
            temp_times=(0.0,),
            temp_values=(temperature,),
            waveform=waveform,
            w=w,
            phase=phase,
            hold=hold,
            name=name,
        )

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a JSON-ready dict (tuples as lists; :meth:`from_dict` reads it)."""
        d = asdict(self)
        d.pop("_arr", None)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scenario:
        """A scenario from :meth:`to_dict`'s form, strictly (:func:`check_fields`)."""
        return cls(**check_fields(d))


def check_fields(d: Any) -> dict[str, Any]:
    """``d`` if it has the form of ``Scenario.to_dict()``; else ``ValueError`` naming the field.

    Strict: every field without a default must be present, no others; numbers
    must be JSON numbers (``"20"`` is refused), schedules non-empty lists of them,
    ``waveform`` and ``name`` strings.  The values themselves are ``Scenario``'s to check.
    """
    if not isinstance(d, dict):
        raise ValueError(f"scenario must be a dict of fields; got {type(d).__name__}")
    missing = [k for k in REQUIRED_FIELDS if k not in d]
    if missing:
        raise ValueError(f"scenario is missing field(s) {missing}")
    extra = [k for k in d if k not in ALL_FIELDS]
    if extra:
        raise ValueError(f"scenario has unknown field(s) {extra}; valid: {list(ALL_FIELDS)}")
    for k in SCHEDULE_FIELDS:
        v = d[k]
        if not (isinstance(v, list) and v and all(is_real(x) for x in v)):
            raise ValueError(f"scenario field {k!r} must be a non-empty list of numbers; got {v!r}")
    for k in SCALAR_FIELDS:
        if k in d and not is_real(d[k]):
            raise ValueError(f"scenario field {k!r} must be a number; got {d[k]!r}")
    for k in ("waveform", "name"):
        if k in d and not isinstance(d[k], str):
            raise ValueError(f"scenario field {k!r} must be a string; got {d[k]!r}")
    return d


ALL_FIELDS = ("duration", *SCHEDULE_FIELDS, "waveform", "w", "phase", "hold", "name")
REQUIRED_FIELDS = ("duration", *SCHEDULE_FIELDS)
