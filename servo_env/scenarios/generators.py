"""Scenario generators: small swappable components that draw :class:`Scenario` s.

:class:`RandomScenarios` (the default distribution, documented on the class),
:func:`nominal_scenarios` (the same with the oil held at 45 degC) and
:class:`FixedScenarios` (a stored, e.g. held-out, set; ``scenarios.file`` reads and
writes such sets as JSON).  Reproducibility: every draw comes from the
``numpy.random.Generator`` passed to ``sample``; :meth:`ScenarioGenerator.sample_many`
spawns one child ``SeedSequence`` per scenario, so a set is a pure function of its seed.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from servo_env.common.checks import check_pair, is_real
from servo_env.model.oil import T_NOMINAL, T_RANGE
from servo_env.model.signals import W_MAX, W_MIN
from servo_env.scenarios.file import load_scenarios
from servo_env.scenarios.scenario import CHANNELS, WAVEFORMS, Scenario

Range = float | tuple[float, float]  # a value v, read as (v, v), or a (min, max) range


class ScenarioGenerator(ABC):
    """A source of scenarios.

    Contract: :meth:`sample` returns one :class:`Scenario` of the given ``duration``
    using only ``rng`` for randomness (no state of its own that changes), so that
    the same generator serves many environments without coupling them;
    :meth:`bounds` returns the ``(min, max)`` each channel can take, so that an
    environment can check them against its zone atlas.
    """

    @abstractmethod
    def sample(
        self, rng: np.random.Generator, duration: float, dt: float | None = None
    ) -> Scenario:
        """One scenario; breakpoints are placed on multiples of ``dt`` when given."""

    @abstractmethod
    def bounds(self) -> dict[str, tuple[float, float]]:
        """``{channel: (min, max)}`` for ``v_off``, ``v_amp``, ``t_l``, ``temperature``."""

    def sample_many(
        self, n: int, seed: int, duration: float, dt: float | None = None
    ) -> list[Scenario]:
        """``n`` scenarios, scenario ``k`` drawn from child ``k`` of ``SeedSequence(seed)``."""
        kids = np.random.SeedSequence(seed).spawn(n)
        return [self.sample(np.random.default_rng(s), duration, dt) for s in kids]


def _range(name: str, v: Any, lo: float, hi: float) -> tuple[float, float]:
    """A number ``v`` as ``(v, v)``, or a ``(min, max)`` pair, within ``[lo, hi]``."""
    a, b = (float(v), float(v)) if is_real(v) else check_pair(name, v)
    if not (math.isfinite(a) and math.isfinite(b)) or a > b or a < lo or b > hi:
        raise ValueError(
            f"{name} must be a value or (min, max) range within [{lo:g}, {hi:g}]; got {v!r}"
        )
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

    def __init__(
        self,
        *,
        v_off: Range = (0.10, 0.30),
        v_amp: Range = (0.05, 0.15),
        amp_ratio: Range = (0.25, 0.70),
        t_l: Range = (0.0, 0.232),
        temperature: Range = (30.0, 60.0),
        temp_step: Range = (-1.0, 2.0),
        temp_knot: float = 2.0,
        segment_mean: float = 4.0,
        min_segment: float = 1.0,
        p_hold: float = 1 / 3,
        p_jump: float = 1 / 3,
        waveform: str | Sequence[str] = "sine",
        w: Range = (0.2, 1.0),
        hold: float = 0.5,
    ) -> None:
        self.v_off = _range("v_off", v_off, -1.5, 1.5)
        self.v_amp = _range("v_amp", v_amp, 0.0, 1.5)
        self.amp_ratio = _range("amp_ratio", amp_ratio, 0.0, 10.0)
        if self.amp_ratio[1] <= 0:
            raise ValueError(f"amp_ratio must have max in (0, 10]; got {amp_ratio!r}")
        if max(abs(self.v_off[0]), abs(self.v_off[1])) + self.v_amp[1] > 1.5:
            raise ValueError(
                f"|v_off| + v_amp must stay within [0, 1.5]; got v_off {v_off!r}, v_amp {v_amp!r}"
            )
        self.t_l = _range("t_l", t_l, 0.0, 0.999)
        self.temperature = _range("temperature", temperature, *T_RANGE)
        self.temp_step = _range("temp_step", temp_step, -50.0, 50.0)
        for name, v in (
            ("temp_knot", temp_knot),
            ("segment_mean", segment_mean),
            ("min_segment", min_segment),
            ("hold", hold),
        ):
            if not (is_real(v) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be in (0, inf) s; got {v!r}")
        self.temp_knot, self.segment_mean = float(temp_knot), float(segment_mean)
        self.min_segment, self.hold = float(min_segment), float(hold)
        if not (
            is_real(p_hold)
            and is_real(p_jump)
            and p_hold >= 0
            and p_jump >= 0
            and p_hold + p_jump <= 1
        ):
            raise ValueError(
                f"p_hold, p_jump must be in [0, 1] with sum <= 1; got {p_hold!r}, {p_jump!r}"
            )
        self.p = np.array([p_hold, p_jump, 1.0 - p_hold - p_jump])
        wf = (waveform,) if isinstance(waveform, str) else waveform
        wf = tuple(wf) if isinstance(wf, (tuple, list)) else ()
        if not wf or any(not isinstance(x, str) or x not in WAVEFORMS for x in wf):
            raise ValueError(
                f"waveform must be one of {WAVEFORMS} (or a tuple of them); got {waveform!r}"
            )
        self.waveforms = wf
        self.w = _range("w", w, W_MIN, W_MAX)

    def bounds(self) -> dict[str, tuple[float, float]]:
        """``{channel: (min, max)}`` the scenarios keep to, ``ratio`` included."""
        amp_hi = min(self.v_amp[1], self.amp_ratio[1] * max(abs(self.v_off[0]), abs(self.v_off[1])))
        amp_lo = max(self.v_amp[0], self.amp_ratio[0] * min(abs(self.v_off[0]), abs(self.v_off[1])))
        return {
            "v_off": self.v_off,
            "v_amp": (min(amp_lo, amp_hi), amp_hi),
            "ratio": self.amp_ratio,
            "t_l": self.t_l,
            "temperature": self.temperature,
        }

    def _amp_clamp(self, amp: float, off: float) -> float:
        return min(max(amp, self.amp_ratio[0] * abs(off)), self.amp_ratio[1] * abs(off))

    def sample(
        self, rng: np.random.Generator, duration: float, dt: float | None = None
    ) -> Scenario:
        """One scenario (class docstring); breakpoints on multiples of ``dt`` when given."""
        duration = float(duration)
        if not duration > 0:
            raise ValueError(f"duration must be in (0, inf) s; got {duration}")
        starts_t = [0.0]
        t = 0.0
        while True:
            t += max(self.min_segment, rng.exponential(self.segment_mean))
            if dt:
                t = max(round(t / dt), round(starts_t[-1] / dt) + 1) * dt
            if t >= duration - 1e-9:
                break
            starts_t.append(t)
        times = np.array(starts_t)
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
        # Arrays, which Scenario.__post_init__ stores as its tuple[float, ...] schedules.
        schedule: dict[str, Any] = dict(
            times=times,
            v_off=starts["v_off"],
            v_off_rate=rates["v_off"],
            v_amp=starts["v_amp"],
            v_amp_rate=rates["v_amp"],
            t_l=starts["t_l"],
            t_l_rate=rates["t_l"],
            temp_times=kt,
            temp_values=T,
        )
        return Scenario(
            duration=duration, **schedule, waveform=waveform, w=w, phase=phase, hold=self.hold
        )


def nominal_scenarios(**kwargs: Any) -> RandomScenarios:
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

    def __init__(self, scenarios: str | PathLike[str] | Sequence[Scenario]) -> None:
        if isinstance(scenarios, (str, PathLike)):
            scenarios = load_scenarios(scenarios)
        self.scenarios = list(scenarios)
        if not self.scenarios or not all(isinstance(s, Scenario) for s in self.scenarios):
            raise ValueError("scenarios must be a non-empty list of Scenario (or a file of them)")

    def __len__(self) -> int:
        """The number of scenarios."""
        return len(self.scenarios)

    def __getitem__(self, k: int) -> Scenario:
        """Scenario ``k``."""
        return self.scenarios[k]

    def sample(
        self, rng: np.random.Generator, duration: float, dt: float | None = None
    ) -> Scenario:
        """One of the set, uniformly at random (``duration`` and ``dt`` are not used)."""
        return self.scenarios[int(rng.integers(len(self.scenarios)))]

    def bounds(self) -> dict[str, tuple[float, float]]:
        """``{channel: (min, max)}`` over the envelopes of all the scenarios."""
        envs = [s.envelope() for s in self.scenarios]
        return {c: (min(e[c][0] for e in envs), max(e[c][1] for e in envs)) for c in CHANNELS}


GENERATORS: dict[str, Callable[..., ScenarioGenerator]] = {
    "random": RandomScenarios,
    "nominal": nominal_scenarios,
}


def make_generator(
    spec: str | PathLike[str] | ScenarioGenerator | Sequence[Scenario],
    *,
    waveform: str | Sequence[str] | None = None,
    frequency: float | tuple[float, float] | None = None,
) -> ScenarioGenerator:
    """A generator from a spec.

    ``spec``: a :class:`ScenarioGenerator`; ``"random"`` or ``"nominal"``; a list of
    :class:`Scenario`; or the path of a scenario file.  ``waveform`` and
    ``frequency`` (``w*``, a value or a ``(min, max)`` range) configure the named
    generators and are rejected with any other spec.
    """
    if isinstance(spec, str) and spec in GENERATORS:
        kw: dict[str, Any] = {}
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
            raise ValueError(
                f"scenarios must be one of {sorted(GENERATORS)}, a "
                f"ScenarioGenerator, a list of Scenario or a file; got {spec!r} "
                f"({'a directory' if Path(spec).is_dir() else 'no such file'})"
            )
        return FixedScenarios(spec)
    if isinstance(spec, (list, tuple)):
        return FixedScenarios(spec)
    raise ValueError(
        f"scenarios must be one of {sorted(GENERATORS)}, a ScenarioGenerator, "
        f"a list of Scenario or a file; got {spec!r}"
    )
