"""The ServoTuning core: :class:`~servo_env.envs.core.EnvCore` scored by the zone atlas.

ServoTracking's sibling is ``servo_env.envs.tracking.core.TrackingCore``.
"""

from __future__ import annotations

import numpy as np

from servo_env.atlas.grid import AXES
from servo_env.atlas.lookup import AtlasLookup
from servo_env.atlas.quantities import zone_quantities
from servo_env.atlas.source import resolve_atlas
from servo_env.envs.core import EnvCore
from servo_env.envs.interface import EnvInterface
from servo_env.envs.intervals import C_TEMP, C_TL, C_VAMP, C_VOFF
from servo_env.envs.reward import RewardFunction, make_reward
from servo_env.envs.spread import VALVE_TRAVEL
from servo_env.model.options import ModelOptions
from servo_env.model.packing import P_PR, P_X0
from servo_env.model.params import PlantParams
from servo_env.scenarios.generators import FixedScenarios
from servo_env.scenarios.scenario import Scenario


class TuningCore(EnvCore):
    """``n`` ServoTuning environments: :class:`EnvCore` scored by the zone atlas.

    Each step makes one lookup of the atlas (``atlas.lookup.AtlasLookup``) at the true
    condition and the applied tuning, and pays the env's reward
    (``envs.reward``) of its ``A``, ``B`` and zone margin.  ``atlas``: a path, an
    :class:`~servo_env.atlas.atlas.Atlas` or ``None`` (the shipped one of the config's
    model); its model must be the env's, and the action ranges and scenarios must lie
    in its grid (``ValueError`` otherwise).
    """

    interface: EnvInterface

    def _init_scoring(self, atlas) -> tuple[PlantParams, ModelOptions]:
        """Load the atlas that scores the zone, its lookup and the reward; the plant's base.

        Returns the base parameters and model options of the plant (the atlas's own,
        so that the reward scores the plant that runs).
        """
        cfg = self.cfg
        self.atlas = resolve_atlas(atlas, cfg.cavitation)
        if self.atlas.model.cavitation != cfg.cavitation:
            raise ValueError(
                f"the env's model has cavitation={cfg.cavitation} but the atlas was computed "
                f"with cavitation={self.atlas.model.cavitation} ({self.atlas.model.label()}): "
                "the reward would score another plant.  Pass an atlas of the same model "
                "(python -m servo_env.cli.atlas --out FILE"
                f"{' --cavitation' if cfg.cavitation else ''}) or leave atlas=None"
            )
        self.lookup = AtlasLookup(self.atlas)
        self.reward_fn: RewardFunction = make_reward(cfg.reward)
        self._check_bounds()
        return self.atlas.params(), self.atlas.model

    def _check_bounds(self) -> None:
        """The action ranges and the scenarios (fixed, or the generator's bounds) in the atlas."""
        cfg = self.cfg
        for name, (lo, hi) in (("x0_range", cfg.x0_range), ("p_r_range", cfg.p_r_range)):
            self.atlas.require_within(name[:-6], lo, hi, name)
        if self.spread is not None:  # the valves' travel: where a true opening may go
            for name, (lo, hi) in VALVE_TRAVEL.items():
                self.atlas.require_within(name, lo, hi, "plant_spread (the valves' travel)")
        gen = self.generator
        if isinstance(gen, FixedScenarios):
            # one scenario at a time, so that the error names the one outside
            for i, sc in enumerate(gen.scenarios):
                self.require_scenario(sc, f"scenarios[{i}] ({sc.name!r})")
            return
        gb = gen.bounds()
        for ch in (*AXES[2:], "v_amp"):
            if ch not in gb:
                raise ValueError(f"scenario generator bounds() must give {ch!r}")
            self.atlas.require_within(ch, *gb[ch], "scenarios")

    def require_scenario(self, sc: Scenario, what: str) -> None:
        """``ValueError`` naming ``what`` unless scenario ``sc``'s envelope is in the atlas.

        Its condition channels (``v_off``, ``ratio``, ``t_l``, ``T``, and ``v_amp``):
        outside the grid the reward is not known.
        """
        env = sc.envelope()
        for ch in (*AXES[2:], "v_amp"):
            self.atlas.require_within(ch, *env[ch], what)

    def _make_interface(self) -> EnvInterface:
        """The :class:`~servo_env.envs.interface.EnvInterface`: the maps, reward and atlas."""
        return EnvInterface(self.cfg, self.actions, self.layout, self.reward_fn, self.atlas)

    def _score(self, prm, row, travel, warmup) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The interval's reward and its zone entries of ``info``, from one atlas lookup.

        The lookup is at the true condition (``row``) and the applied tuning (``prm``);
        the warm-up of a reset scores 0.
        """
        # Reward: one atlas lookup for all, at the true condition and the applied tuning.
        ab = self.lookup(
            prm[:, P_X0], prm[:, P_PR], row[:, C_VOFF], row[:, C_VAMP], row[:, C_TL], row[:, C_TEMP]
        )
        q = zone_quantities(ab[:, 0], ab[:, 1])
        count = len(ab)
        reward = np.zeros(count) if warmup else self.reward_fn(q, travel)
        return reward, {
            "in_zone": q["margin"] >= 0.0,
            "gain_advantage_db": q["gain_advantage"],
            "peak_margin_db": q["peak_margin"],
            "zone_margin_db": q["margin"],
        }
