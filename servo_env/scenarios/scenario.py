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

**Generators** are small swappable components (:class:`ScenarioGenerator`):
:class:`RandomScenarios` (the default distribution, documented on the class),
:func:`nominal_scenarios` (the same with the oil held at 45 degC) and
:class:`FixedScenarios` (a stored, e.g. held-out, set).  :func:`save_scenarios`
and :func:`load_scenarios` write and read a set as JSON.  Reproducibility: every
draw comes from the ``numpy.random.Generator`` passed to ``sample``;
:meth:`ScenarioGenerator.sample_many` spawns one child ``SeedSequence`` per
scenario, so a set is a pure function of its seed.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, field
from itertools import pairwise
from os import PathLike
from pathlib import Path

import numpy as np

from servo_env.common.checks import check_pair, is_real
from servo_env.model.oil import T_NOMINAL, T_RANGE

SCENARIO_FORMAT = 1
WAVEFORMS = ("sine", "square", "two_step")
SCHEDULE_FIELDS = ("times", "v_off", "v_off_rate", "v_amp", "v_amp_rate", "t_l", "t_l_rate",
                   "temp_times", "temp_values")
SCALAR_FIELDS = ("duration", "w", "phase", "hold")
CHANNELS = ("v_off", "v_amp", "ratio", "t_l", "temperature")  # ratio = v_amp / v_off


def _floats(name, v) -> tuple[float, ...]:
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
    w : input frequency ``w*`` (rad per unit ``t*``; ``w* = 1`` is 22.07 Hz), > 0.
    phase : input phase (rad).
    hold : level duration of ``"two_step"`` (s), > 0.
    name : free label.

    Valid values (``ValueError`` otherwise, naming the field): ``v_amp >= 0``,
    ``|v_off| + v_amp <= 1.5`` (servovalve rating + 50 %), ``0 <= t_l < 1`` and the
    temperature in ``oil.T_RANGE``, all checked at every knot (the channels are
    linear in between, so that bounds the whole schedule).
    """

    duration: float
    times: tuple
    v_off: tuple
    v_off_rate: tuple
    v_amp: tuple
    v_amp_rate: tuple
    t_l: tuple
    t_l_rate: tuple
    temp_times: tuple
    temp_values: tuple
    waveform: str = "sine"
    w: float = 0.5
    phase: float = 0.0
    hold: float = 0.5
    name: str = ""
    _arr: dict = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in SCHEDULE_FIELDS:
            object.__setattr__(self, name, _floats(name, getattr(self, name)))
        for name in SCALAR_FIELDS:
            v = getattr(self, name)
            if not is_real(v):
                raise ValueError(f"scenario {name} must be a number; got {v!r}")
            object.__setattr__(self, name, float(v))
        for name in ("waveform", "name"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"scenario {name} must be a string; got "
                                 f"{getattr(self, name)!r}")
        self.validate()
        arr = {k: np.asarray(getattr(self, k)) for k in SCHEDULE_FIELDS}
        object.__setattr__(self, "_arr", arr)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field and its valid range."""
        # Plain Python over the (short) tuples: an env draws a scenario at every reset,
        # and numpy's per-call overhead on arrays of a few elements made this 61 us.
        def finite(name, v):
            if not all(math.isfinite(x) for x in (v if isinstance(v, tuple) else (v,))):
                raise ValueError(f"scenario {name} must be finite; got {v!r}")

        for name in ("duration", "w", "phase", "hold", "times", "v_off", "v_off_rate", "v_amp",
                     "v_amp_rate", "t_l", "t_l_rate", "temp_times", "temp_values"):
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
                raise ValueError(f"scenario {name} must have one entry per segment ({n}); "
                                 f"got {len(getattr(self, name))}")
        tt = self.temp_times
        if len(tt) < 1 or len(tt) != len(self.temp_values):
            raise ValueError("scenario temp_times and temp_values must be non-empty and of "
                             "equal length")
        if tt[0] != 0.0 or any(b - a <= 0 for a, b in pairwise(tt)):
            raise ValueError("scenario temp_times must start at 0 and increase strictly")
        if self.waveform not in WAVEFORMS:
            raise ValueError(f"scenario waveform must be one of {WAVEFORMS}; "
                             f"got {self.waveform!r}")
        if not self.w > 0:
            raise ValueError(f"scenario w must be in (0, inf); got {self.w}")
        if not self.hold > 0:
            raise ValueError(f"scenario hold must be in (0, inf) s; got {self.hold}")
        seg = [e - t for e, t in zip((*times[1:], self.duration), times, strict=True)]

        def knots(name):  # each channel at the start and at the end of every segment
            v = getattr(self, name)
            return (*v, *(x + r * g for x, r, g in zip(v, getattr(self, name + "_rate"), seg,
                                                         strict=True)))

        off, amp, tl = knots("v_off"), knots("v_amp"), knots("t_l")
        if min(amp) < 0:
            raise ValueError(f"scenario v_amp must be in [0, 1.5]; got {min(amp):g}")
        worst = max(abs(o) + a for o, a in zip(off, amp, strict=True))
        if worst > 1.5 + 1e-12:
            raise ValueError("scenario |v_off| + v_amp must be in [0, 1.5] "
                             f"(servovalve rating + 50 %); got {worst:g}")
        bad = [x for x in tl if not 0 <= x < 1]
        if bad:
            raise ValueError(f"scenario t_l must be in [0, 1); got {bad[0]:g}")
        bad = [x for x in self.temp_values if not T_RANGE[0] <= x <= T_RANGE[1]]
        if bad:
            raise ValueError(f"scenario temperature must be in [{T_RANGE[0]:g}, {T_RANGE[1]:g}] "
                             f"degC; got {bad[0]:g}")

    # ------------------------------------------------------------------ evaluation
    def values(self, t) -> dict:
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

    def rates(self, t) -> dict:
        """Slopes (per s) of ``v_off`` and ``v_amp`` on the segment holding ``t``; 0 outside."""
        a = self._arr
        t = np.asarray(t, dtype=float)
        k = np.searchsorted(a["times"], np.clip(t, 0.0, self.duration), side="right") - 1
        inside = (t >= 0.0) & (t < self.duration)
        return {"v_off": np.where(inside, a["v_off_rate"][k], 0.0),
                "v_amp": np.where(inside, a["v_amp_rate"][k], 0.0)}

    def envelope(self) -> dict:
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
    def constant(cls, v_off=0.15, v_amp=0.1, t_l=0.058, temperature=T_NOMINAL, *,
                 duration=20.0, waveform="sine", w=0.5, phase=0.0, hold=0.5,
                 name="") -> Scenario:
        """A scenario holding one condition (the thesis's ``0.15 + 0.1 sin`` by default)."""
        return cls(duration=duration, times=(0.0,), v_off=(v_off,), v_off_rate=(0.0,),
                   v_amp=(v_amp,), v_amp_rate=(0.0,), t_l=(t_l,), t_l_rate=(0.0,),
                   temp_times=(0.0,), temp_values=(temperature,), waveform=waveform, w=w,
                   phase=phase, hold=hold, name=name)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("_arr", None)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> Scenario:
        """A scenario from :meth:`to_dict`'s form, strictly (``scenario_file.check_fields``)."""
        from servo_env.scenarios.file import check_fields

        return cls(**check_fields(d))


# ---------------------------------------------------------------------- generators
class ScenarioGenerator(ABC):
    """A source of scenarios.

    Contract: :meth:`sample` returns one :class:`Scenario` of the given ``duration``
    using only ``rng`` for randomness (no state of its own that changes), so that
    the same generator serves many environments without coupling them;
    :meth:`bounds` returns the ``(min, max)`` each channel can take, so that an
    environment can check them against its zone atlas.
    """

    @abstractmethod
    def sample(self, rng: np.random.Generator, duration: float,
               dt: float | None = None) -> Scenario:
        """One scenario; breakpoints are placed on multiples of ``dt`` when given."""

    @abstractmethod
    def bounds(self) -> dict:
        """``{channel: (min, max)}`` for ``v_off``, ``v_amp``, ``t_l``, ``temperature``."""

    def sample_many(self, n: int, seed: int, duration: float,
                    dt: float | None = None) -> list[Scenario]:
        """``n`` scenarios, scenario ``k`` drawn from child ``k`` of ``SeedSequence(seed)``."""
        kids = np.random.SeedSequence(seed).spawn(n)
        return [self.sample(np.random.default_rng(s), duration, dt) for s in kids]


def _range(name, v, lo, hi):
    """A number ``v`` as ``(v, v)``, or a ``(min, max)`` pair, within ``[lo, hi]``."""
    a, b = (float(v), float(v)) if is_real(v) else check_pair(name, v)
    if not (math.isfinite(a) and math.isfinite(b)) or a > b or a < lo or b > hi:
        raise ValueError(f"{name} must be a value or (min, max) range within [{lo:g}, {hi:g}]; "
                         f"got {v!r}")
    return a, b


class RandomScenarios(ScenarioGenerator):
    """The default scenario distribution: jumps and slow ramps of input and load, drifting oil.

    All within the shipped atlas's bounds.  For a scenario of ``duration`` s:

    * **Segments.**  Breakpoints form a renewal process with gaps
      ``max(min_segment, Exp(segment_mean))`` (defaults 1 s and 4 s, so about
      five segments in 20 s), rounded to the control interval ``dt``.
    * **Start.**  ``v_off ~ U(v_off)`` (0.10-0.30), ``v_amp ~ U(v_amp[0],
      min(v_amp[1], amp_ratio[1] v_off))`` clamped to ``amp_ratio[0] v_off`` from
      below (0.05-0.15, ``amp_ratio`` 0.25-0.70: the command's trough stays at least
      30 % of its offset, so it never crosses zero and the DCV never switches, and
      the zone atlas covers it -- ``atlas.py`` on why the ratio stops at 0.70), ``t_l ~ U(t_l)``
      (0-0.232, i.e. up to four times the thesis's friction load 0.058).
    * **Each later segment**, each of the three channels independently: with
      probability ``p_hold`` (1/3) it holds; with ``p_jump`` (1/3) it jumps to a
      fresh draw from its range and holds there; otherwise it ramps linearly from
      where it is to a fresh draw reached at the segment's end.  ``v_amp`` is then
      clamped into ``[amp_ratio[0], amp_ratio[1]] v_off`` at both ends of every
      segment (the constraints are linear, so they hold throughout).
    * **Oil temperature.**  ``T(0) ~ U(temperature)`` (30-60 degC); knots every
      ``temp_knot`` (2 s) with increments ``U(temp_step)`` (-1 to +2 degC: the oil
      warms on average by 0.25 degC/s, an episode compressing minutes of the rig's
      warm-up), reflected into the range.  A degenerate range (``(45, 45)``) holds
      it constant.
    * **Input.**  ``waveform`` (``"sine"``; or a tuple to draw from uniformly),
      ``w*`` log-uniform on ``w`` (0.2-1.0, i.e. 4.4-22 Hz, around the new
      configuration's resonance) or fixed if a number, ``phase ~ U(0, 2 pi)``;
      ``hold`` (0.5 s) for ``"two_step"``.
    """

    def __init__(self, *, v_off=(0.10, 0.30), v_amp=(0.05, 0.15), amp_ratio=(0.25, 0.70),
                 t_l=(0.0, 0.232), temperature=(30.0, 60.0), temp_step=(-1.0, 2.0),
                 temp_knot=2.0, segment_mean=4.0, min_segment=1.0, p_hold=1 / 3,
                 p_jump=1 / 3, waveform="sine", w=(0.2, 1.0), hold=0.5):
        self.v_off = _range("v_off", v_off, -1.5, 1.5)
        self.v_amp = _range("v_amp", v_amp, 0.0, 1.5)
        self.amp_ratio = _range("amp_ratio", amp_ratio, 0.0, 10.0)
        if self.amp_ratio[1] <= 0:
            raise ValueError(f"amp_ratio must have max in (0, 10]; got {amp_ratio!r}")
        if max(abs(self.v_off[0]), abs(self.v_off[1])) + self.v_amp[1] > 1.5:
            raise ValueError("|v_off| + v_amp must stay within [0, 1.5]; "
                             f"got v_off {v_off!r}, v_amp {v_amp!r}")
        self.t_l = _range("t_l", t_l, 0.0, 0.999)
        self.temperature = _range("temperature", temperature, *T_RANGE)
        self.temp_step = _range("temp_step", temp_step, -50.0, 50.0)
        for name, v in (("temp_knot", temp_knot), ("segment_mean", segment_mean),
                        ("min_segment", min_segment), ("hold", hold)):
            if not (is_real(v) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be in (0, inf) s; got {v!r}")
        self.temp_knot, self.segment_mean = float(temp_knot), float(segment_mean)
        self.min_segment, self.hold = float(min_segment), float(hold)
        if not (is_real(p_hold) and is_real(p_jump) and p_hold >= 0 and p_jump >= 0
                and p_hold + p_jump <= 1):
            raise ValueError(f"p_hold, p_jump must be in [0, 1] with sum <= 1; "
                             f"got {p_hold!r}, {p_jump!r}")
        self.p = np.array([p_hold, p_jump, 1.0 - p_hold - p_jump])
        wf = (waveform,) if isinstance(waveform, str) else waveform
        wf = tuple(wf) if isinstance(wf, (tuple, list)) else ()
        if not wf or any(not isinstance(x, str) or x not in WAVEFORMS for x in wf):
            raise ValueError(f"waveform must be one of {WAVEFORMS} (or a tuple of them); "
                             f"got {waveform!r}")
        self.waveforms = wf
        self.w = _range("w", w, 1e-3, 100.0)

    def bounds(self) -> dict:
        amp_hi = min(self.v_amp[1], self.amp_ratio[1] * max(abs(self.v_off[0]),
                                                             abs(self.v_off[1])))
        amp_lo = max(self.v_amp[0], self.amp_ratio[0] * min(abs(self.v_off[0]),
                                                             abs(self.v_off[1])))
        return {"v_off": self.v_off, "v_amp": (min(amp_lo, amp_hi), amp_hi),
                "ratio": self.amp_ratio, "t_l": self.t_l, "temperature": self.temperature}

    def _amp_clamp(self, amp, off):
        return min(max(amp, self.amp_ratio[0] * abs(off)), self.amp_ratio[1] * abs(off))

    def sample(self, rng, duration, dt=None) -> Scenario:
        duration = float(duration)
        if not duration > 0:
            raise ValueError(f"duration must be in (0, inf) s; got {duration}")
        times = [0.0]
        t = 0.0
        while True:
            t += max(self.min_segment, rng.exponential(self.segment_mean))
            if dt:
                t = max(round(t / dt), round(times[-1] / dt) + 1) * dt
            if t >= duration - 1e-9:
                break
            times.append(t)
        times = np.array(times)
        n = len(times)
        seg = np.append(times[1:], duration) - times
        off0 = rng.uniform(*self.v_off)
        amp0 = self._amp_clamp(rng.uniform(*self.v_amp), off0)
        starts = {"v_off": np.empty(n), "v_amp": np.empty(n), "t_l": np.empty(n)}
        ends = {k: np.empty(n) for k in starts}
        first = {"v_off": off0, "v_amp": amp0, "t_l": rng.uniform(*self.t_l)}
        rngs = {"v_off": self.v_off, "v_amp": self.v_amp, "t_l": self.t_l}
        for k in range(n):
            for c in ("v_off", "v_amp", "t_l"):
                u = rng.random()
                mode = 0 if u < self.p[0] else (1 if u < self.p[0] + self.p[1] else 2)
                fresh = rng.uniform(*rngs[c])
                prev = first[c] if k == 0 else ends[c][k - 1]
                if k == 0 and mode == 1:
                    mode = 0  # a jump at t = 0 is no jump
                if mode == 0:
                    starts[c][k] = ends[c][k] = prev
                elif mode == 1:
                    starts[c][k] = ends[c][k] = fresh
                else:
                    starts[c][k], ends[c][k] = prev, fresh
            starts["v_amp"][k] = self._amp_clamp(starts["v_amp"][k], starts["v_off"][k])
            ends["v_amp"][k] = self._amp_clamp(ends["v_amp"][k], ends["v_off"][k])
        rates = {c: (ends[c] - starts[c]) / seg for c in starts}
        # Temperature knots.
        lo, hi = self.temperature
        kt = np.arange(0.0, duration + self.temp_knot, self.temp_knot)
        T = np.empty(len(kt))
        T[0] = rng.uniform(lo, hi)
        steps = rng.uniform(*self.temp_step, size=len(kt) - 1)
        for j in range(1, len(kt)):
            x = T[j - 1] + steps[j - 1]
            if x > hi:
                x = 2 * hi - x
            if x < lo:
                x = 2 * lo - x
            T[j] = min(max(x, lo), hi)
        waveform = self.waveforms[int(rng.integers(len(self.waveforms)))]
        w = float(np.exp(rng.uniform(np.log(self.w[0]), np.log(self.w[1]))))
        if self.w[0] == self.w[1]:
            w = self.w[0]  # exactly the value asked for
        phase = float(rng.uniform(0.0, 2 * np.pi))
        return Scenario(duration=duration, times=times, v_off=starts["v_off"],
                        v_off_rate=rates["v_off"], v_amp=starts["v_amp"],
                        v_amp_rate=rates["v_amp"], t_l=starts["t_l"], t_l_rate=rates["t_l"],
                        temp_times=kt, temp_values=T, waveform=waveform, w=w, phase=phase,
                        hold=self.hold)


def nominal_scenarios(**kwargs) -> RandomScenarios:
    """:class:`RandomScenarios` with the oil held at the nominal 45 degC (no drift)."""
    kwargs.setdefault("temperature", (T_NOMINAL, T_NOMINAL))
    return RandomScenarios(**kwargs)


class FixedScenarios(ScenarioGenerator):
    """A fixed set (e.g. a held-out benchmark set loaded from a file).

    ``sample`` picks one uniformly with ``rng`` (so episodes stay reproducible
    per seed); an environment can also be reset onto scenario ``k`` with
    ``reset(options={"scenario": k})``.  A scenario shorter than the episode holds
    its last condition.
    """

    def __init__(self, scenarios):
        if isinstance(scenarios, (str, PathLike)):
            from servo_env.scenarios.file import load_scenarios

            scenarios = load_scenarios(scenarios)
        self.scenarios = list(scenarios)
        if not self.scenarios or not all(isinstance(s, Scenario) for s in self.scenarios):
            raise ValueError("scenarios must be a non-empty list of Scenario (or a file of them)")

    def __len__(self):
        return len(self.scenarios)

    def __getitem__(self, k) -> Scenario:
        return self.scenarios[k]

    def sample(self, rng, duration, dt=None) -> Scenario:
        return self.scenarios[int(rng.integers(len(self.scenarios)))]

    def bounds(self) -> dict:
        envs = [s.envelope() for s in self.scenarios]
        return {c: (min(e[c][0] for e in envs), max(e[c][1] for e in envs)) for c in CHANNELS}


GENERATORS = {"random": RandomScenarios, "nominal": nominal_scenarios}


def make_generator(spec, *, waveform=None, frequency=None) -> ScenarioGenerator:
    """A generator from a spec.

    ``spec``: a :class:`ScenarioGenerator`; ``"random"`` or ``"nominal"``; a list of
    :class:`Scenario`; or the path of a scenario file.  ``waveform`` and
    ``frequency`` (``w*``, a value or a ``(min, max)`` range) configure the named
    generators and are rejected with any other spec.
    """
    if isinstance(spec, str) and spec in GENERATORS:
        kw = {}
        if waveform is not None:
            kw["waveform"] = waveform
        if frequency is not None:
            kw["w"] = frequency
        return GENERATORS[spec](**kw)
    if waveform is not None or frequency is not None:
        raise ValueError("waveform and frequency apply only to scenarios='random' or 'nominal'")
    if isinstance(spec, ScenarioGenerator):
        return spec
    if isinstance(spec, (str, PathLike)):
        if not Path(spec).is_file():
            raise ValueError(f"scenarios must be one of {sorted(GENERATORS)}, a "
                             f"ScenarioGenerator, a list of Scenario or a file; got {spec!r} "
                             f"({'a directory' if Path(spec).is_dir() else 'no such file'})")
        return FixedScenarios(spec)
    if isinstance(spec, (list, tuple)):
        return FixedScenarios(spec)
    raise ValueError(f"scenarios must be one of {sorted(GENERATORS)}, a ScenarioGenerator, "
                     f"a list of Scenario or a file; got {spec!r}")



def __getattr__(name):
    # The file format lives in ``scenario_file`` (which imports this module); its two
    # functions are still found here, where callers have always imported them from.
    if name in ("load_scenarios", "save_scenarios"):
        from servo_env.scenarios import file as scenario_file

        return getattr(scenario_file, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
