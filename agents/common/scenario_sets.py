"""The fixed scenario sets: validation (for EvalCallback) and the held-out test set.

Each set is half nominal oil (45 degC throughout) and half drifting oil (the
default ``RandomScenarios``), drawn from fixed seeds that training never uses:
training draws its scenarios from the env's own seeds (``train.py --seed``,
children of ``SeedSequence(seed)`` per env), the sets below from
``SeedSequence(SEEDS[name] + k)``.  ``python -m agents.common.scenario_sets`` rewrites
the files in ``agents/data/``; the files, not this code, are the benchmark.
"""

from __future__ import annotations

from pathlib import Path

from agents.common.paths import DATA
from servo_env import MAX_EPISODE_STEPS
from servo_env.scenarios.file import read_scenario_set, save_scenarios
from servo_env.scenarios.generators import RandomScenarios, nominal_scenarios

SEEDS = {"val": 7_000_000, "test": 9_000_000}
SIZES = {"val": 8, "test": 24}  # per half
CONTROL_INTERVAL = 0.1
DURATION = MAX_EPISODE_STEPS * CONTROL_INTERVAL


def path_of(name: str) -> Path:
    """``val``/``test`` -> the shipped file; anything else is taken as a path."""
    return DATA / f"scenarios_{name}.json" if name in SEEDS else Path(name)


def build(name: str):
    """The scenarios of set ``name`` and each one's group (``nominal``/``drift``).

    ``SIZES[name]`` nominal scenarios (seed ``SEEDS[name]``), then as many drifting ones
    (``SEEDS[name] + 1``).
    """
    n = SIZES[name]
    nominal = nominal_scenarios().sample_many(n, SEEDS[name], DURATION, CONTROL_INTERVAL)
    drift = RandomScenarios().sample_many(n, SEEDS[name] + 1, DURATION, CONTROL_INTERVAL)
    return nominal + drift, ["nominal"] * n + ["drift"] * n


def load(name: str) -> tuple[list, list[str]]:
    """Scenarios of a set and each one's group (``nominal``/``drift``, or ``all``).

    The groups are the file's ``meta.groups``: one non-empty string per scenario, or
    absent (every scenario in ``all``); anything else is a ``ValueError`` naming the file.
    """
    path = path_of(name)
    scen, meta = read_scenario_set(path)
    groups = meta.get("groups")
    if groups is None:
        return scen, ["all"] * len(scen)
    if (
        not isinstance(groups, list)
        or len(groups) != len(scen)
        or not all(isinstance(g, str) and g for g in groups)
    ):
        raise ValueError(
            f"scenario file {path}: meta.groups must be a list of {len(scen)} non-empty "
            f"strings, one per scenario; got {groups!r:.80}"
        )
    return scen, groups


def main() -> int:
    """Rewrite every set's file in ``agents/data/`` (seed and groups in its ``meta``); 0."""
    DATA.mkdir(parents=True, exist_ok=True)
    for name in SEEDS:
        scen, groups = build(name)
        save_scenarios(path_of(name), scen, {"set": name, "seed": SEEDS[name], "groups": groups})
        print(f"wrote {path_of(name)} ({len(scen)} scenarios)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
