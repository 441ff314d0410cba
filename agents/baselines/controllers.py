"""Baseline tuners with the SB3 policy interface ``predict(obs, state, episode_start)``.

* :class:`FixedTuning` -- one tuning held all episode (``fixed``: the thesis's
  desirable 5 turns / 100 psi, ``x0`` 0.379, ``p_r`` 0.1).
* :class:`ZoneTableController` -- the thesis's own method, looked up: a
  :class:`agents.baselines.tables.ZoneTable` of the best tuning per ``(v_off, v_amp, t_l)``
  made offline from the zone atlas of the *nominal* plant (45 degC), indexed
  online by the condition that :class:`agents.baselines.estimator.ConditionEstimator`
  reads off the observations.  ``oracle=True`` instead reads the true
  condition, oil temperature included, from the env's ``info`` and searches the
  full atlas for the best tuning at it (:class:`agents.baselines.search.TuningSearch`):
  an upper bound showing what estimation and the nominal-plant assumption cost.
* :class:`ZoneAdaptiveController` (``zone-adaptive``) -- the thesis's on-line
  computer done properly: it identifies the full condition, load and oil
  temperature included, from the observations alone
  (:class:`agents.baselines.identification.ConditionIdentifier`: least squares on the motor's
  torque balance) and takes the atlas's best tuning at it, as the oracle does.

Every policy works on a single env (``obs`` of shape ``(obs_dim,)``) and on a
vector env (``(n, obs_dim)``).  Policies that need the env's ``info`` (the oracle)
expose ``observe_infos(infos)``; the evaluation loop calls it after every step.
"""

from __future__ import annotations

import numpy as np

from agents.baselines.estimator import ConditionEstimator
from agents.baselines.identification import ConditionIdentifier, identifier_for
from agents.baselines.search import TuningSearch
from agents.baselines.tables import DEFAULT_TABLE, ZoneTable
from servo_env.atlas.atlas import Atlas
from servo_env.atlas.source import resolve_atlas
from servo_env.envs.interface import (
    INFO_CONDITION,
    NOMINAL_TUNING,
    info_calibrations,
    info_conditions,
    interface_of,
)


class _Policy:
    """Shared batching of ``predict``: single observations are promoted to a batch of one."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs, dtype=float)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if episode_start is None:
            episode_start = np.zeros(len(batch), dtype=bool)
        act = self._act(batch, np.atleast_1d(np.asarray(episode_start, bool)))
        return (act[0] if single else act), state

    def _act(self, obs, episode_start) -> np.ndarray:
        raise NotImplementedError


class FixedTuning(_Policy):
    """Hold one tuning, ``(x0, p_r)``, whatever happens."""

    def __init__(self, env, x0: float = NOMINAL_TUNING[0], p_r: float = NOMINAL_TUNING[1]):
        self.map = interface_of(env).actions
        self.x0, self.p_r = x0, p_r

    def _act(self, obs, episode_start):
        return np.repeat(
            self.map.action(self.x0, self.p_r, effective=False)[None], len(obs), axis=0
        )


class ZoneTableController(_Policy):
    """Look the tuning up in a zone table (module docstring).

    Arguments: ``env`` (to read its action ranges and sampling); ``table`` a
    :class:`ZoneTable`, a path, or ``None``: the shipped table
    (``agents/data/zone_table.json``), or one built from ``atlas`` at the nominal
    temperature if an atlas is given; ``atlas`` (default the shipped one); ``oracle``;
    ``window`` of the estimator in control intervals.
    """

    def __init__(self, env, table=None, atlas=None, *, oracle: bool = False, window: int = 4):
        iface = interface_of(env)
        self.map = iface.actions
        if atlas is None:  # the env's own: the one that scores it, of the env's model
            atlas = iface.atlas
        self.atlas = atlas if isinstance(atlas, Atlas) else Atlas.load(atlas)
        self.oracle = oracle
        if oracle:
            self._search = TuningSearch(self.atlas)
            self._cond: dict[str, np.ndarray] | None = None
            self._calibration: np.ndarray | None = None
        else:
            if table is None:
                # The shipped table was made from the shipped thesis-model atlas; any other
                # atlas (a user's, or the floored model's) gets a table of its own.
                shipped = ZoneTable.load(DEFAULT_TABLE)
                table = (
                    shipped
                    if (
                        shipped.model == self.atlas.model.as_dict()
                        and self.atlas.meta == resolve_atlas(None).meta
                    )
                    else ZoneTable.build(self.atlas)
                )
            elif not isinstance(table, ZoneTable):
                table = ZoneTable.load(table)
            if table.model != self.atlas.model.as_dict():
                raise ValueError(
                    f"the zone table was made for model {table.model}, the env's "
                    f"atlas for {self.atlas.model.as_dict()}"
                )
            self.table = table
            self.window = window
            self._est: ConditionEstimator | None = None
            self._layout = iface.observations
            self._dt_star = iface.dt_star
        self.last_estimate: dict | None = None

    def observe_infos(self, infos) -> None:
        """The true condition of the interval just run (used only when ``oracle``).

        Under a plant spread, the valves' calibration too (``info["plant"]``).
        """
        if self.oracle:
            self._cond = dict(zip(INFO_CONDITION, info_conditions(infos).T, strict=True))
            self._calibration = info_calibrations(infos)

    def oracle_actions(self, infos) -> np.ndarray:
        """The oracle's actions ``(n, 2)`` for the true conditions in ``infos``."""
        self.observe_infos(infos)
        return self._oracle()

    def _oracle(self) -> np.ndarray:
        cond = self._cond
        if cond is None:
            raise RuntimeError("oracle=True needs observe_infos(infos) before an oracle action")
        x0, pr, _ = self._search(*(cond[k] for k in INFO_CONDITION))
        self.last_estimate = cond
        return self.map.action(x0, pr, calibration=self._calibration)

    def _act(self, obs, episode_start):
        n = len(obs)
        if self.oracle:
            if self._cond is None or len(self._cond["v_off"]) != n:
                raise RuntimeError(
                    "oracle=True needs observe_infos(infos) (the reset infos first) before predict"
                )
            return self._oracle()
        else:
            if self._est is None or self._est.n != n:
                self._est = ConditionEstimator(n, self._layout, self._dt_star, self.window)
                episode_start = np.ones(n, dtype=bool)
            self._est.reset(episode_start)
            est = self._est.update(obs)
            self.last_estimate = est
            x0, pr = self.table.lookup(est["v_off"], est["v_amp"], est["t_l"])
        return self.map.action(x0, pr)


class ZoneAdaptiveController(_Policy):
    """Identify the full condition online, then take the atlas's best tuning at it.

    Arguments: ``env`` (action ranges, sampling and the atlas that scores it);
    ``atlas`` (default the env's); ``window`` of the identifier in control intervals;
    ``restart``: identify with :class:`agents.baselines.identification.RestartingIdentifier`
    (the window dropped after a detected jump: ``zone-adaptive-cd``), its thresholds
    ``restart_kwargs``; ``input_fit``: the input from the command's sine fit
    (``agents.baselines.input_fit``) instead of the window's envelope (``zone-adaptive-cd``
    fits it; ``docs/data/identification_trials.json`` measures what that buys); ``load_ramp``:
    the torque balance lets the load ramp over the window (``zone-adaptive-cd`` does).
    ``last_estimate`` holds the identified ``v_off``, ``v_amp``,
    ``t_l``, ``gamma`` and ``temperature`` of the last call (``evaluate.py`` reports their
    errors).
    """

    def __init__(
        self,
        env,
        atlas=None,
        *,
        window: int = 4,
        restart: bool = False,
        restart_kwargs=None,
        input_fit: bool = False,
        load_ramp: bool = False,
    ):
        iface = interface_of(env)
        self.map = iface.actions
        self.atlas = (
            iface.atlas
            if atlas is None
            else (atlas if isinstance(atlas, Atlas) else Atlas.load(atlas))
        )
        self._search = TuningSearch(self.atlas)
        self.window = window
        self.iface = iface
        self._ident: ConditionIdentifier | None = None
        self._restart = restart
        self._restart_kwargs = dict(restart_kwargs or {})
        self._input_fit = input_fit
        self._load_ramp = load_ramp
        self.last_estimate: dict | None = None

    def _act(self, obs, episode_start):
        n = len(obs)
        if self._ident is None or self._ident.n != n:
            self._ident = identifier_for(
                self.iface,
                self.atlas,
                n,
                self.window,
                self._restart,
                input_fit=self._input_fit,
                load_ramp=self._load_ramp,
                **self._restart_kwargs,
            )
            episode_start = np.ones(n, dtype=bool)
        self._ident.reset(episode_start)
        est = self._ident.update(obs)
        self.last_estimate = est
        return self.tuning_at(np.stack([est[k] for k in INFO_CONDITION], axis=1))

    def tuning_at(self, cond: np.ndarray) -> np.ndarray:
        """The actions ``(n, 2)`` of the atlas's best tunings at conditions ``cond`` ``(n, 4)``.

        ``(v_off, v_amp, t_l, temperature)`` per env: what it sends for an identified
        condition.
        """
        x0, pr, _ = self._search(*np.asarray(cond, float).T)
        return self.map.action(x0, pr)
