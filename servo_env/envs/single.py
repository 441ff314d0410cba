"""servo_env/ServoTuning-v1: online tuning of the new configuration, single and batched.

:class:`TuningCore` (``envs/core.py``) is the one implementation: ``n``
environments held in numpy arrays, advanced by one call of the plant core
(``model.integrator.simulate``) per step and scored by one batched atlas lookup.
:class:`ServoTuningEnv` (here) is the Gymnasium environment (a core with
``n = 1``); ``envs.vector.ServoTuningVectorEnv`` and ``envs.sb3.ServoTuningVecEnv``
are the vector environments (a core with ``n = num_envs``).  The options common
to all three are :class:`EnvConfig` (``envs/config.py``); what a tuner sends, sees
and is paid is defined once in ``envs/interface.py``.

Every public entry point checks all its arguments before it changes anything
(``common/checks.py``: real numbers, exact shapes, seeds that are integers >= 0), and a
failure in the middle of a call (``integrator.IntegrationError``) leaves everything as
it was, generators included (``envs/core.py``: compute, then commit).

Design choices (each also stated where it is implemented):

* **Time.**  A step is one control interval, default 0.1 s of rig time, i.e.
  ``t* = omega_h 0.1 = 13.87`` (``omega_h = 138.7 rad/s``).  Episode time
  ``t = 0`` is the first observation; the plant is started at rest at the
  static equilibrium for the command's offset at ``t = -dt`` and run through one
  warm-up interval so that the first observation holds real samples.
* **Independence.**  Every per-environment computation (equilibrium, plant,
  lookup, noise) depends only on that environment's own data, so an environment
  gives the same trajectory bit for bit alone or in any batch.
* **Command.**  ``v_i = v_off(t) + v_amp(t) s(w* t* + phase)`` with absolute
  ``t*``, so the waveform's phase is continuous across steps; offset and
  amplitude ramps are integrated exactly (``signals.py``).  Scenario breakpoints
  are on the control-interval grid; a user scenario's breakpoint inside an
  interval takes effect at the next boundary.
* **Plant parameters** are held constant over an interval at the interval's
  midpoint values: ``t_l`` and, through the oil temperature,
  ``gamma``, ``c_im``, ``c_em`` (``oil.params_at_temperature``); ``alpha``,
  ``tau_v`` and the model options (``model.options.ModelOptions``: the pressure
  floor, ``delta``, ``phi_eps``) are those the atlas was computed with.  The
  default model is the thesis's equations (no pressure floor);
  ``cavitation=True`` takes the vacuum-floored plant and its own shipped atlas,
  and an atlas of the other model is refused.
* **Set-points.**  Action ``a in [-1, 1]^2`` maps to ``x0`` log-uniformly on
  ``x0_range`` (gain and peak are smooth in ``log x0``) and to ``p_r`` linearly
  on ``p_r_range``; optional rate limits move each set-point by at most
  ``rate * dt`` per step; the applied set-point holds through the interval.
* **Relief sag** (optional, ``docs/model.md``: the setting sagged about 6 % under an
  oscillating flow): while ``v_amp > 0`` the relief valve opens at
  ``(1 - relief_sag) p_r``; plant and reward both see the sagged value.
* **Plant spread** (optional, ``plant_spread=``, ``envs/spread.py``): each episode
  draws the valves' calibration errors from its seed, and the valves open at
  ``x0 (1 + d_x0)`` and ``p_r s (1 + d_p_r)`` (clipped to the atlas's grid); plant and
  reward both see the true openings, ``info["plant"]`` the factors.  Off by default:
  the same bits as without the option.
* **Reward condition.**  The reward and ``info`` use the condition at the
  interval's midpoint (the condition the applied tuning faced, not a jump the
  tuner could not have seen coming) and the applied (sagged) tuning.
* **Integration tolerance** ``rtol = 1e-6``, ``atol = 1e-8`` (the plant's own
  default is 1e-7/1e-9): observations differ from the tighter run by ~1e-6, far
  below any sensor, at a quarter less work.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding

from servo_env.atlas.atlas import Atlas
from servo_env.common.checks import ResetNeededError, check_actions, check_options, check_seed
from servo_env.envs.config import EnvConfig
from servo_env.envs.core import CoreInterface, EnvCore
from servo_env.envs.interface import info_dicts
from servo_env.envs.reset import RESET_OPTIONS
from servo_env.envs.tuning_core import TuningCore
from servo_env.scenarios.scenario import Scenario

if TYPE_CHECKING:  # render imports matplotlib: only when rendering
    from servo_env.envs.render import EpisodeHistory, HumanViewer

__all__ = ["ServoTuningEnv"]


class ServoTuningEnv(CoreInterface, gym.Env):
    """Online tuning of the new configuration of a rotary electrohydraulic servo.

    ## Description

    The plant is the "new configuration" of Leung (1989): a servovalve feeds one
    line to a hydraulic motor through a directional valve, the other chamber
    returns to tank through a metering orifice ``x0`` and a relief valve set to a
    back pressure ``p_r``.  It is driven open-loop by a command
    ``v_i(t) = v_off + v_amp s(t)`` (``s`` a zero-mean unit sine by default; square
    and two-step inputs as options) against a load torque ``t_l``, while a
    scenario (``scenarios/``) moves ``v_off``, ``v_amp`` and ``t_l`` by jumps and
    slow ramps and the oil temperature drifts, changing the plant's damping and
    leakage (``docs/model.md``, "Parameter drift").  The agent is the thesis's proposed
    on-line computer: every control interval it sets ``x0`` and ``p_r`` to keep
    the tuning in the operating zone -- steady-state gain at least, and
    resonance peak at most, the conventional configuration's for the same
    condition (thesis chapter 7).

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: ``a[0]`` the metering orifice,
    ``x0 = exp(log x0_min + (a[0] + 1)/2 (log x0_max - log x0_min))`` (default
    0.05-1.5, log-uniform); ``a[1]`` the relief setting,
    ``p_r = p_r_min + (a[1] + 1)/2 (p_r_max - p_r_min)`` (default 0-0.5).  Actions
    outside the box are clipped (counted in ``info``).  An action must be real
    numbers (a list or an array of a float or integer dtype; no strings, complex
    numbers or bools) of shape exactly ``(2,)``, all finite; anything else raises
    ``ValueError`` and changes nothing.  With ``rate_limits`` each set-point moves
    at most ``rate * control_interval`` per step towards its target.

    ## Observation Space

    ``Box(-10, 10, (4 m + 2 [+ 1],), float32)``, ``m = n_samples`` (default 16,
    so 66 elements), sampled at ``t_k + j dt/m``, ``j = 1..m``, within the last
    interval (``(value - centre) / scale``, about ``[-1, 1]`` in use):

    | index | element | centre, scale |
    |---|---|---|
    | ``0 .. m-1`` | speed ``phi = omega/omega_max`` (tachometer) | 0.25, 0.25 |
    | ``m .. 2m-1`` | chamber pressure ``p1 = P1/P_s`` | 0.5, 0.5 |
    | ``2m .. 3m-1`` | chamber pressure ``p2 = P2/P_s`` | 0.5, 0.5 |
    | ``3m .. 4m-1`` | the command ``v_i`` (the tuner knows its own) | 0.2, 0.25 |
    | ``4m`` | ``x0`` set-point applied, in action coordinates | 0, 1 |
    | ``4m+1`` | ``p_r`` set-point applied, in action coordinates | 0, 1 |
    | ``4m+2`` | oil temperature (only with ``observe_temperature``) | 45 degC, 15 |

    Speed and pressures pass through the sensor model (``model/sensors.py``: optional
    white noise and a tachometer ripple at seven times shaft speed); the
    set-points are the applied ones (after rate limits), not the sagged relief
    setting the plant sees.

    ## Rewards

    Default ``envs.reward.ZoneMarginReward``:
    ``r = clip(min(G - G_c, P_c - P), -10, 3) - 0.1 travel`` (dB), the zone margin
    of the applied tuning for the true condition of the interval (input offset and
    amplitude, load, oil temperature, relief sag) minus a penalty on set-point
    travel ``(|du_x0| + |du_p_r|)/2``.  ``reward="gain_subject_to_peak"``:
    ``r = clip(G - G_c if P <= P_c else P_c - P, -10, 6) - 0.1 travel``.  ``G``,
    ``P`` are the sine-input steady-state gain and resonance peak over all
    frequencies (``analysis/zone.py``): a property of tuning and condition, not of the
    current input frequency or waveform.  They are interpolated from the zone atlas
    (``atlas/atlas.py``), whose error against direct computation is tested.

    ## Starting State

    Scenario drawn from the generator (default ``generators.RandomScenarios``:
    ``v_off`` U(0.10, 0.30), ``v_amp`` U(0.05, 0.15) clamped to 0.25-0.70 ``v_off``, ``t_l``
    U(0, 0.232), oil 30-60 degC, sine with ``w*`` log-uniform 0.2-1.0 and a
    random phase).  Tuning uniform in the action box (``initial_tuning``).  The
    plant rests at the static equilibrium for ``v_off`` one interval before
    ``t = 0`` and runs through that interval, whose samples form the first
    observation.

    ## Episode End

    Truncation by the time limit, ``max_episode_steps`` (registered 200 steps =
    20 s of rig time = ``t*`` 2774).  Made by ``gym.make``, the env also truncates
    itself at ``horizon`` steps (200), counted by the env: Gymnasium's ``TimeLimit``
    zeroes its count before it passes a ``reset`` on, so after a reset the env refused
    it would truncate late; the env's own count goes on with the episode.

    There is no termination: the model has no physical failure mode within the action
    range, so ``terminated`` is always ``False``.  The speed stays below 0.5 and the
    pressures within ``+-3.1 P_s``, the energy bound of
    ``tests/test_env_properties.py``.  They exceed supply when ``x0`` closes on the
    spinning motor, which then pumps its outlet, and, since the thesis's model has no
    floor, fall below tank pressure, even below vacuum, where the motor pumps a chamber
    out; with ``cavitation=True`` they stay above vacuum.  An integrator failure raises
    ``integrator.IntegrationError`` (a defect, not an outcome) and leaves the state
    unchanged.

    ## Arguments

    ``gymnasium.make("servo_env/ServoTuning-v1", render_mode=None, atlas=None, **options)``:
    ``render_mode`` ``None``, ``"rgb_array"`` or ``"human"``; ``atlas`` a path or
    ``Atlas`` (default the shipped one of the env's model: ``servo_env/data/atlas.npz``,
    or ``atlas_cavitation.npz`` with ``cavitation=True``); ``options`` the
    fields of :class:`EnvConfig`: ``control_interval`` (0.1 s), ``n_samples`` (16),
    ``horizon`` (200), ``scenarios`` ("random"), ``waveform``, ``frequency``,
    ``reward`` ("zone_margin"), ``x0_range`` ((0.05, 1.5)), ``p_r_range``
    ((0, 0.5)), ``rate_limits`` (None), ``sensors`` (None), ``relief_sag`` (0),
    ``dcv_delay`` (0), ``initial_tuning`` ("random"), ``observe_temperature``
    (False), ``cavitation`` (False: the thesis's equations, no pressure floor),
    ``plant_spread`` (None: the valves are their dials), ``rtol``, ``atol``,
    ``num_threads`` (1).  ``reset(seed=..., options={"scenario": s})``
    runs a given ``Scenario`` (or index of a fixed set); ``"initial_tuning"``
    overrides the start tuning.  ``seed`` is ``None`` or an integer >= 0 (Python or
    numpy; ``checks.SeedError``, a ``ValueError`` and a ``gymnasium.error.Error``,
    otherwise); ``options`` ``None`` or a dict with only those two keys.  A reset
    that raises has changed nothing, ``np_random`` included.  ``render()`` before
    the first ``reset()`` raises ``gymnasium.error.ResetNeeded``.

    ## Version History

    * v1, servo-tune 0.3: the ``plant_spread`` option (off by default: the environment
      is unchanged, bit for bit).
    * v1 (``servo_env/ServoTuning-v1``, servo-tune 0.2): the same environment as v0
      under Gymnasium's namespaced id, registered so that v0's change of default plant
      has a version of its own.
    * v0 (``ServoTuning-v0``): initial version.  Since the ``cavitation`` option
      (servo-tune 0.1), the default plant is the thesis's equations (no pressure
      floor); the earlier default, both chambers floored at vacuum, is
      ``cavitation=True``.  Deprecated in 0.2 (a warning), removed in 0.3.
    """

    # The core and options behind it (a subclass with another task replaces both).
    core_class: type[EnvCore] = TuningCore
    config_class: type[EnvConfig] = EnvConfig
    # gymnasium.Env declares metadata an attribute of the instance, not a ClassVar
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
    }

    def __init__(
        self, render_mode: str | None = None, atlas: str | Atlas | None = None, **options: Any
    ) -> None:
        unknown = set(options) - set(self.config_class.names())
        if unknown:
            raise ValueError(
                f"unknown argument(s) {sorted(unknown)}; valid: "
                f"{['render_mode', 'atlas', *self.config_class.names()]}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of "
                f"{self.metadata['render_modes']}; got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.config = self.config_class(**options)
        self._core = self.core_class(1, self.config, atlas)
        self.observation_space = self._core.observation_space
        self.action_space = self._core.action_space
        self._history: EpisodeHistory | None = None
        self._viewer: HumanViewer | None = None
        self._all = np.zeros(1, dtype=np.int64)

    @property
    def atlas(self) -> Atlas:
        """The zone atlas that scores the env's reward (``AttributeError`` if none does)."""
        core = self._core
        if not isinstance(core, TuningCore):
            raise AttributeError(f"{type(self).__name__} has no atlas: no atlas scores it")
        return core.atlas

    @property
    def scenario(self) -> Scenario | None:
        """The current episode's scenario."""
        return self._core.scenarios[0]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: ``(obs, info)``; ``seed`` and ``options`` are checked first.

        ``options`` may hold ``scenario`` and ``initial_tuning``; nothing changes (not even
        the generator) unless the whole reset succeeds.
        """
        # Gymnasium's ``super().reset(seed=...)`` would reseed before the options are
        # checked; here the new generator is installed only once the whole reset worked.
        seed, options = self.check_reset(seed=seed, options=options)
        fresh_seed = None
        base = self._np_random
        if seed is None and base is None:
            base, fresh_seed = seeding.np_random()
        p = self._core.prepare_reset(self._all, [seed], options, rngs=[base])
        history = None
        if self.render_mode is not None:
            from servo_env.envs.render import EpisodeHistory

            history = EpisodeHistory(self._core.dt)
        obs, _, _, _, info = self._core.commit(p)
        self._np_random = self._core.rngs[0]
        if seed is not None:
            self._np_random_seed = seed
        elif fresh_seed is not None:
            self._np_random_seed = fresh_seed
        info = info_dicts(info)[0]
        if history is not None:
            self._history = history
            self._record(info, None)
            if self.render_mode == "human":
                self.render()
        return obs[0].copy(), info

    def check_reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int | None, dict[str, Any]]:
        """``(seed, options)`` validated as :meth:`reset` takes them; nothing changes.

        Raises the ``ValueError`` that :meth:`reset` would.
        """
        seed = check_seed(seed)
        options = check_options(options, RESET_OPTIONS)
        self._core.check_reset_options(self._all, options)
        return seed, options

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` ``(2,)`` for one control interval: Gymnasium's five-tuple."""
        a = check_actions(action, (2,))
        obs, reward, terminated, truncated, info = self._core.commit(
            self._core.prepare_step(a[None, :], checked=True)
        )
        info = info_dicts(info)[0]
        r = float(reward[0])
        if self.render_mode is not None:
            self._record(info, r)
            if self.render_mode == "human":
                self.render()
        # Made by gym.make (which sets the spec), the env also counts its own time limit:
        # TimeLimit zeroes its count before the reset it passes on, even one refused here.
        own_limit = self.spec is not None and int(self._core.k[0]) >= self.config.horizon
        return obs[0].copy(), r, bool(terminated[0]), bool(truncated[0]) or own_limit, info

    def _record(self, info: dict[str, Any], reward: float | None) -> None:
        c = self._core
        cast("EpisodeHistory", self._history).append(  # reset has made it
            c.k[0], c.readings[0], c.cmd[0], info, reward
        )

    def render(self) -> np.ndarray | None:
        """The episode so far as an RGB ``uint8`` image (``rgb_array``), or shown (``human``)."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode="
                "'rgb_array' or 'human' to the constructor"
            )
            return None
        if self._history is None:
            raise ResetNeededError("render() needs an episode: call reset() first")
        from servo_env.envs.render import HumanViewer, draw_episode

        img = draw_episode(self._history)
        if self.render_mode == "rgb_array":
            return img
        if self._viewer is None:
            self._viewer = HumanViewer()
        self._viewer.show(img)
        return None

    def close(self) -> None:
        """Close the ``human`` window, if one is open."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
