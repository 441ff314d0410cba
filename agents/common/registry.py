"""Every tuner by name: what it is, what it uses when it runs, and how to build it.

One table, :data:`TUNERS`, names each tuner of both envs once; ``servo-evaluate``, the
residual wrappers, the imitation teachers, the datasets, the tracking benchmark and the
cards build a tuner through :func:`make` (or, for a shipped learned tuner, load the
runs of :attr:`TunerSpec.runs`), so a name means one tuner everywhere.

As in Gymnasium's env registry, a non-learned tuner's ``entry_point`` is a
``"module:attribute"`` string imported when the tuner is made: this module sits at the
bottom of the layers and names the tuners of every layer above it without importing
them.

What a tuner **uses** when it runs, each level including the ones before it:

* ``observations``: what the env returns (the observation, and the infos' applied
  tuning), nothing else;
* ``model``: also the plant's model (the atlas, the thesis's zone table, the torque
  balance of the identification);
* ``condition``: also the true condition of the interval just run (an oracle);
* ``future``: also what is to come (the episode's schedule, or a simulation ahead from
  the true state): a bound, not a tuner a rig could run.

``ALGOS``: what ``servo-train`` trains and ``servo-evaluate`` loads as ``ALGO:PATH``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import import_module
from types import MappingProxyType

from servo_env import ENV_ID, TRACKING_ID

ALGOS = ("ppo", "sac", "recurrentppo")
TUNING, TRACKING = ENV_ID, TRACKING_ID
USES = ("observations", "model", "condition", "future")
SETTINGS = ("ideal", "realistic", "spread")
# The identification of the benchmark's zone-mpc (agents.baselines.identification):
# the input from the command's sine fit, the load let ramp over the window.
IDENTIFICATION = MappingProxyType({"input_fit": True, "load_ramp": True})


@dataclass(frozen=True)
class TunerSpec:
    """One tuner of :data:`TUNERS`.

    ``entry_point`` ``"module:attribute"`` and ``kwargs`` build a non-learned tuner
    (:func:`make`); a learned one has instead ``algo`` (``ppo``, ``offline`` for
    ``agents.learning.offline``, ``step-student`` for ``agents.learning.step_student``)
    and ``runs``, its shipped seeds' model files under ``agents/data/``, trained in
    ``setting``.  A tuner with neither is a reference or a yardstick that its benchmark
    computes itself (``conventional`` of ServoTuning, ``held-hindsight``).
    ``env_kwargs``: env options the tuner runs under.
    """

    name: str
    env_id: str
    uses: str
    summary: str
    entry_point: str | None = None
    kwargs: Mapping = field(default_factory=dict)
    algo: str | None = None
    runs: tuple[str, ...] = ()
    setting: str = "ideal"
    env_kwargs: Mapping = field(default_factory=dict)

    @property
    def learned(self) -> bool:
        """Whether the tuner is a trained policy (its ``runs``)."""
        return self.algo is not None


def _seeds(folder: str, file: str = "model.zip") -> tuple[str, ...]:
    return tuple(f"agents/data/{folder}/s{k}/{file}" for k in range(1, 6))


_SPECS = (
    # ServoTuning-v1
    TunerSpec(
        "conventional", TUNING, "observations", "the conventional circuit: the zone's reference"
    ),
    TunerSpec(
        "fixed",
        TUNING,
        "observations",
        "the thesis's desirable tuning, 5 turns and 100 psi, held",
        "agents.baselines.controllers:FixedTuning",
    ),
    TunerSpec(
        "zone-table",
        TUNING,
        "model",
        "the thesis's zone table, looked up at a condition estimated from the observations",
        "agents.baselines.controllers:ZoneTableController",
    ),
    TunerSpec(
        "zone-adaptive",
        TUNING,
        "model",
        "the thesis's on-line computer: the condition identified, the atlas's best tuning",
        "agents.baselines.controllers:ZoneAdaptiveController",
    ),
    TunerSpec(
        "zone-mpc",
        TUNING,
        "model",
        "the identification restarting after a jump, then an 8-step receding-horizon plan",
        "agents.baselines.receding:ZoneMPCController",
        IDENTIFICATION,
    ),
    TunerSpec(
        "zone-mpc-valves",
        TUNING,
        "model",
        "zone-mpc with the valves' calibration identified online, for a plant not its model",
        "agents.baselines.receding:ZoneMPCController",
        {**IDENTIFICATION, "valves": True},
    ),
    TunerSpec(
        "zone-oracle",
        TUNING,
        "condition",
        "the atlas's best tuning at the true condition (the greedy yardstick)",
        "agents.baselines.controllers:ZoneTableController",
        {"oracle": True},
    ),
    TunerSpec(
        "zone-oracle-mpc",
        TUNING,
        "condition",
        "zone-mpc's plan at the true condition (the imitation teacher)",
        "agents.baselines.receding:ZoneMPCController",
        {"oracle": True},
    ),
    TunerSpec(
        "zone-planner",
        TUNING,
        "future",
        "the clairvoyant plan of the episode's set-point path: the bound",
        "agents.baselines.planner:ZonePlannerController",
    ),
    TunerSpec("ppo", TUNING, "observations", "PPO, ideal setting", algo="ppo", runs=_seeds("ppo")),
    TunerSpec(
        "policy",
        TUNING,
        "observations",
        "a DAgger student on zone-mpc's rollouts, fitted to the reward; ideal setting",
        algo="ppo",
        runs=_seeds("policy"),
    ),
    TunerSpec(
        "student-mpc",
        TUNING,
        "model",
        "a DAgger student correcting zone-mpc, ideal setting",
        algo="ppo",
        runs=_seeds("student_mpc"),
    ),
    TunerSpec(
        "bc",
        TUNING,
        "observations",
        "behaviour cloning of the oracle's Minari dataset",
        algo="offline",
        runs=tuple(f"agents/data/offline/bc{s}.pt" for s in ("", "_s1", "_s2", "_s3", "_s4")),
    ),
    TunerSpec(
        "iql",
        TUNING,
        "observations",
        "implicit Q-learning on the oracle's Minari dataset",
        algo="offline",
        runs=tuple(f"agents/data/offline/iql{s}.pt" for s in ("", "_s1", "_s2", "_s3", "_s4")),
    ),
    TunerSpec(
        "ppo-rig",
        TUNING,
        "observations",
        "PPO, realistic setting",
        algo="ppo",
        runs=_seeds("ppo_rig"),
        setting="realistic",
    ),
    TunerSpec(
        "residual-mpc",
        TUNING,
        "model",
        "residual PPO correcting zone-mpc, realistic setting",
        algo="ppo",
        runs=_seeds("residual_mpc"),
        setting="realistic",
    ),
    TunerSpec(
        "residual-mpc-valves",
        TUNING,
        "model",
        "residual PPO correcting zone-mpc-valves, fine-tuned across the plant spread",
        algo="ppo",
        runs=_seeds("residual_mpc_valves"),
        setting="spread",
    ),
    # ServoTracking-v0
    TunerSpec(
        "conventional",
        TRACKING,
        "observations",
        "the conventional circuit in the velocity loop",
        "agents.baselines.tracking:nominal_tuning",
        env_kwargs={"circuit": "conventional"},
    ),
    TunerSpec(
        "fixed",
        TRACKING,
        "observations",
        "the thesis's desirable tuning, 5 turns and 100 psi, held",
        "agents.baselines.tracking:nominal_tuning",
    ),
    TunerSpec(
        "best-fixed",
        TRACKING,
        "observations",
        "the held tuning of best validation return",
        "agents.baselines.tracking:best_fixed",
    ),
    TunerSpec(
        "settling-table",
        TRACKING,
        "model",
        "the settling-time optimiser's tuning at the nominal condition, held",
        "agents.baselines.tracking:settling_table",
    ),
    TunerSpec(
        "ppo-tracking",
        TRACKING,
        "observations",
        "PPO, each seed's model of best validation return",
        algo="ppo",
        runs=_seeds("ppo_tracking", "best/best_model.zip"),
    ),
    TunerSpec(
        "ppo-tracking-spread",
        TRACKING,
        "observations",
        "ppo-tracking fine-tuned across the plant spread with the rig's sensors",
        algo="ppo",
        runs=_seeds("ppo_tracking_spread", "best/best_model.zip"),
        setting="spread",
    ),
    TunerSpec(
        "step-student",
        TRACKING,
        "observations",
        "step-oracle learned by DAgger: every grid tuning's next reward scored from the "
        "last eight observations, the best sent",
        algo="step-student",
        runs=_seeds("step_student", "model.npz"),
    ),
    TunerSpec(
        "step-student-spread",
        TRACKING,
        "observations",
        "step-student's recipe across the plant spread with the rig's sensors",
        algo="step-student",
        runs=_seeds("step_student_spread", "model.npz"),
        setting="spread",
    ),
    TunerSpec(
        "step-model",
        TRACKING,
        "model",
        "step-oracle's search from the identified state, load and reference, on the model",
        "agents.baselines.step_model:StepModel",
    ),
    TunerSpec(
        "step-oracle",
        TRACKING,
        "future",
        "each step the grid tuning of best next-interval reward, simulated from the true state",
        "agents.baselines.tracking:StepOracle",
    ),
    TunerSpec(
        "track-planner",
        TRACKING,
        "future",
        "a beam search over the whole episode from the true state: the bound",
        "agents.baselines.track_planner:TrackPlanner",
    ),
    TunerSpec(
        "held-hindsight",
        TRACKING,
        "future",
        "per episode, the best held tuning of the grid on that very episode",
    ),
)
TUNERS: Mapping[tuple[str, str], TunerSpec] = MappingProxyType(
    {(s.env_id, s.name): s for s in _SPECS}
)


def spec(name: str, env_id: str = TUNING) -> TunerSpec:
    """The tuner ``name`` of ``env_id``; ``ValueError`` naming the registered ones."""
    try:
        return TUNERS[(env_id, name)]
    except KeyError:
        raise ValueError(
            f"unknown tuner {name!r} of {env_id}: the registered ones are "
            f"{', '.join(names(env_id))}"
        ) from None


def names(env_id: str = TUNING, *, learned: bool | None = None) -> tuple[str, ...]:
    """The registered tuners of ``env_id`` (only the learned or non-learned ones if given)."""
    return tuple(
        s.name for s in _SPECS if s.env_id == env_id and (learned is None or s.learned == learned)
    )


def make(name: str, *args, env_id: str = TUNING):
    """The non-learned tuner ``name``: its entry point called with ``args`` and its kwargs.

    A learned tuner, the reference and the yardsticks a benchmark computes itself are
    refused (``ValueError``): a name means the one tuner registered under it.
    """
    s = spec(name, env_id)
    if s.entry_point is None:
        what = "a learned tuner: load its runs" if s.learned else "computed by its benchmark"
        raise ValueError(f"tuner {name!r} of {env_id} is {what}, not made")
    module, _, attr = s.entry_point.partition(":")
    return getattr(import_module(module), attr)(*args, **s.kwargs)


BASELINES = names(TUNING, learned=False)
"""The non-learned ServoTuning tuners ``servo-evaluate`` knows by name."""
