"""The batched core of servo_env/ServoTracking-v0: ServoTuning's core, loop closed.

:class:`TrackingCore` is ``envs.tuning_core.TuningCore``'s sibling over the one shared
``envs.core.EnvCore``; it differs in two things:

* the plant runs in its velocity loop (``ModelOptions(eps=config.eps)``), so the
  scenario's command ``v_i(t)`` (steps, square waves, sines on ramping offsets) is
  the speed reference ``phi_ref`` the loop follows;
* the reward is ``tracking.reward.TrackingReward`` of the *measured* speed, taken
  where the core takes its sensor readings (``observe``: after every pending call
  of a commit is computed, so a refused or failed call still changes nothing).

Everything else -- actions, observation frame (whose command channel is the
reference), scenarios, rate limits, sensors, seeding, compute-then-commit -- is the
shared core's.  The true condition stays in ``info["condition"]`` for analysis; no
atlas is loaded, and the core has none (nor a lookup or a zone reward).
"""

from __future__ import annotations

import numpy as np

from servo_env.envs.core import EnvCore
from servo_env.envs.pending import Pending
from servo_env.envs.tracking.config import TrackingConfig
from servo_env.envs.tracking.interface import TrackingInterface
from servo_env.envs.tracking.reward import TrackingReward
from servo_env.model.options import ModelOptions
from servo_env.model.packing import CONVENTIONAL, P_CONFIG, PHI
from servo_env.model.params import PlantParams


class TrackingCore(EnvCore):
    """``n`` tracking environments in numpy arrays (module docstring)."""

    cfg: TrackingConfig
    interface: TrackingInterface

    def __init__(self, n: int, config, atlas=None, *, max_steps: int | None = None):
        super().__init__(n, config, atlas, max_steps=max_steps)
        if self.cfg.circuit == "conventional":
            self.prm[:, P_CONFIG] = CONVENTIONAL

    def _init_scoring(self, atlas) -> tuple[PlantParams, ModelOptions]:
        """No atlas; the tracking reward; the rig's parameters in the closed loop."""
        cfg = self.cfg
        if not isinstance(cfg, TrackingConfig):
            raise ValueError(f"config must be a TrackingConfig; got {type(cfg).__name__}")
        if atlas is not None:
            raise ValueError(
                "ServoTracking's reward is measured, not looked up: atlas must be None; "
                f"got {atlas!r}"
            )
        self.tracking_reward = TrackingReward(cfg.reward, cfg.error_scale, cfg.travel_weight)
        return PlantParams(), ModelOptions(cavitation=cfg.cavitation, eps=cfg.eps)

    def _make_interface(self) -> TrackingInterface:
        """The :class:`~servo_env.envs.tracking.interface.TrackingInterface`."""
        return TrackingInterface(self.cfg, self.actions, self.layout, self.tracking_reward)

    def require_scenario(self, sc, what: str) -> None:
        """Nothing to check against: the closed loop runs at any condition it is given."""

    def _score(self, prm, row, travel, warmup):
        """Placeholders, filled from the readings by :meth:`observe`."""
        count = len(prm)
        return np.zeros(count), {
            "tracking_error": np.zeros(count),
            "tracking_error_true": np.zeros(count),
            "reference": np.zeros(count),
            "speed": np.zeros(count),
        }

    def preview(self, actions) -> np.ndarray:
        """The reward every environment's next step would earn with ``actions``, on true speed.

        A simulator's privilege, for clairvoyant yardsticks: the step is computed
        (:meth:`prepare_step`) and scored by the env's one reward on the *true* speed
        ``phi`` (no sensor reading is drawn, so no generator moves), then dropped: the
        core is left exactly as it was.  ``(n,)``.
        """
        p = self.prepare_step(actions)
        err = p.rows["cmd"] - p.rows["samples"][:, :, PHI]
        return self.tracking_reward(err, p.out[4]["travel"])

    def observe(self, p: Pending) -> None:
        """The readings (``EnvCore.observe``), then the reward and errors from them.

        ``tracking_error`` is the reward's normalised error of the measured speed,
        ``tracking_error_true`` the same of the true speed (a simulator's privilege,
        for analysis), ``reference`` and ``speed`` the interval's last reference and
        measured speed.  A reset's warm-up interval scores 0.
        """
        if p.sensed is None:
            return
        super().observe(p)
        _, reward, _, _, info = p.out
        cmd = p.rows["cmd"]
        meas = p.rows["readings"][:, :, 0]
        err = cmd - meas
        fresh = p.rows["k"] > 0
        reward[:] = np.where(fresh, self.tracking_reward(err, info["travel"]), 0.0)
        info["tracking_error"][:] = self.tracking_reward.error(err)
        info["tracking_error_true"][:] = self.tracking_reward.error(
            cmd - p.rows["samples"][:, :, PHI]
        )
        info["reference"][:] = cmd[:, -1]
        info["speed"][:] = meas[:, -1]
