"""Whether ``zone-planner`` bounds every shipped tuner on episodes beyond the shipped sets.

    .venv/bin/python bench/bench_bound.py [--per-kind 25] [--against DIR] [--settings S]

Draws ``--per-kind`` seeded scenarios of each kind of :func:`kinds`, 200 by default:
the env's own generator and its nominal-oil twin; conditions that hold (oil at 45
degC, or warming); the thesis's input (``v_off`` 0.15, ``v_amp`` 0.1) with load steps,
or with the thesis's load held; and the chapter-4 square and step inputs.  It runs
``make run``'s tuners of each setting on them, the two settings side by side
(``evaluate.py --scenarios FILE --no-figures``: the Makefile's ``IDEAL`` and
``REALISTIC_SET`` with its ``REALISTIC`` options, read from the Makefile, so that the
check follows the benchmark).  On each episode a tuner's **excess** is its episode
reward less the planner's (the largest over a learned tuner's seeds); an episode with
an excess above ``report.VIOLATION_TOL`` beats the bound.  Writes
``bench/results/bound.json``: per setting, the episodes each tuner beats the planner
on, the largest excess (tuner, episode), the planner's mean and the seconds of the run.
``conventional``, the zone's reference circuit (reward 0 by definition), is no tuning
of the new configuration and is left out, as the benchmark's gap table leaves it out.

``--against DIR``: run only ``zone-planner`` and compare it with the other tuners'
rows of ``DIR/SETTING/episodes.csv`` of an earlier run on the same scenarios (a
planner refined, the tuners unchanged).
"""

from __future__ import annotations

import argparse
import csv
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _report import write_result

ROOT = Path(__file__).resolve().parent.parent
SEED = 11_000_000  # kind k draws from SEED + k: apart from the val (7e6) and test (9e6) sets
PLANNER = "zone-planner"
REFERENCE = "conventional"  # the zone's reference circuit, not a tuning: no tuner's bound


def kinds():
    """``{kind: generator}`` of the episodes (module docstring)."""
    from servo_env.scenarios.generators import RandomScenarios, nominal_scenarios

    thesis = {"v_off": 0.15, "v_amp": 0.1}  # the thesis's input (docs/env.md)
    held = {"p_hold": 1.0, "p_jump": 0.0}
    return {
        "random": RandomScenarios(),
        "nominal": nominal_scenarios(),
        "steady": nominal_scenarios(**held),
        "warm_up": RandomScenarios(**held, temperature=(30.0, 60.0), temp_step=(1.0, 2.0)),
        "load_steps": nominal_scenarios(**thesis, p_hold=0.0, p_jump=1.0),
        "thesis": nominal_scenarios(**thesis, t_l=0.058),
        "square": RandomScenarios(waveform="square"),
        "two_step": RandomScenarios(waveform="two_step"),
    }


def make_variable(name: str) -> str:
    """The value of ``NAME := ...`` in the Makefile."""
    m = re.search(rf"^{name} := (.+)$", (ROOT / "Makefile").read_text(), re.M)
    if m is None:
        raise SystemExit(f"Makefile: no {name} := line")
    return m.group(1).strip()


def settings() -> dict[str, tuple[str, list[str]]]:
    """``{setting: (policies, env-kwargs args)}`` of ``make run``."""
    realistic = shlex.split(make_variable("REALISTIC"))[1:]  # after --env-kwargs
    return {
        "ideal": (make_variable("IDEAL"), []),
        "realistic": (
            make_variable("REALISTIC_SET"),
            ["--env-kwargs", *realistic],
        ),
    }


def write_scenarios(path: Path, per_kind: int) -> list[str]:
    """The scenario file of the check; returns each episode's kind."""
    from agents.common.scenario_sets import CONTROL_INTERVAL, DURATION
    from servo_env.scenarios.file import save_scenarios

    scen, groups = [], []
    for k, (kind, gen) in enumerate(kinds().items()):
        scen += gen.sample_many(per_kind, SEED + k, DURATION, CONTROL_INTERVAL)
        groups += [kind] * per_kind
    save_scenarios(path, scen, {"set": "bound", "seed": SEED, "groups": groups})
    return groups


def rewards(path: Path) -> dict[str, np.ndarray]:
    """``{policy: (runs, episodes)}`` episode rewards of an ``episodes.csv``."""
    rows: dict[str, dict[int, dict[int, float]]] = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows.setdefault(r["policy"], {}).setdefault(int(r["run"]), {})[int(r["episode"])] = (
                float(r["episode_reward"])
            )
    return {
        p: np.array([[e[j] for j in sorted(e)] for _, e in sorted(runs.items())])
        for p, runs in rows.items()
    }


def check(planner: np.ndarray, tuners: dict[str, np.ndarray], groups: list[str]) -> dict:
    """Per tuner: the episodes it beats ``planner`` ``(episodes,)`` on and its largest excess."""
    from agents.benchmark.report import VIOLATION_TOL

    out, worst = {}, {"excess": -np.inf}
    for name, r in tuners.items():
        excess = r.max(axis=0) - planner
        beaten = np.flatnonzero(excess > VIOLATION_TOL)
        j = int(np.argmax(excess))
        out[name] = {
            "episodes_beaten": len(beaten),
            "max_excess": round(float(excess[j]), 4),
            "beaten": [{"episode": int(b), "kind": groups[b]} for b in beaten],
        }
        if excess[j] > worst["excess"]:
            worst = {"excess": round(float(excess[j]), 4), "tuner": name, "episode": j}
    return {"tuners": out, "largest_excess": worst}


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-kind", type=int, default=25, help="episodes of each kind (>= 1)")
    ap.add_argument("--out", type=Path, default=None, help="evaluate.py's output (a temp dir)")
    ap.add_argument("--against", type=Path, default=None, help="an earlier run's --out")
    ap.add_argument("--settings", default="ideal,realistic", help="comma-separated")
    args = ap.parse_args(argv)
    if args.per_kind < 1:
        ap.error(f"--per-kind must be >= 1; got {args.per_kind}")
    out = args.out or Path(tempfile.mkdtemp(prefix="bound-"))
    out.mkdir(parents=True, exist_ok=True)
    scen_file = out / "scenarios.json"
    groups = write_scenarios(scen_file, args.per_kind)
    payload: dict = {"episodes": len(groups), "per_kind": args.per_kind, "seed": SEED}
    payload["tuners_from"] = "this run" if args.against is None else str(args.against)
    payload["kinds"] = sorted(set(groups), key=groups.index)
    chosen = args.settings.split(",")
    if not chosen or any(c not in settings() for c in chosen):
        ap.error(f"--settings must name some of {sorted(settings())}; got {args.settings!r}")
    procs = {}
    for setting, (policies, extra) in settings().items():
        if setting not in chosen:
            continue
        if args.against is not None:
            policies = PLANNER
        cmd = [sys.executable, str(ROOT / "evaluate.py"), "--policies", policies]
        cmd += ["--scenarios", str(scen_file), "--no-figures", "--out", str(out / setting)]
        procs[setting] = (
            time.perf_counter(),
            subprocess.Popen(cmd + extra, cwd=ROOT, stdout=subprocess.DEVNULL),
        )
    ended: dict[str, float] = {}
    while len(ended) < len(procs):  # each setting's own time, whichever ends first
        for setting, (_, proc) in procs.items():
            if setting not in ended and proc.poll() is not None:
                ended[setting] = time.perf_counter()
        time.sleep(0.5)
    for setting, (t0, proc) in procs.items():
        if proc.returncode != 0:
            raise SystemExit(f"evaluate.py failed in the {setting} setting ({proc.returncode})")
        seconds = ended[setting] - t0
        got = rewards(out / setting / "episodes.csv")
        base = got if args.against is None else rewards(args.against / setting / "episodes.csv")
        tuners = {p: r for p, r in base.items() if p not in (PLANNER, REFERENCE)}
        res = check(got[PLANNER][0], tuners, groups)
        res["seconds"] = round(seconds, 1)
        res["planner_mean"] = round(float(got[PLANNER][0].mean()), 4)
        payload[setting] = res
        n = sum(v["episodes_beaten"] for v in res["tuners"].values())
        print(f"{setting}: {n} (tuner, episode) above the planner; largest", res["largest_excess"])
    path = write_result("bound", payload)
    lines = [
        f"### bound ({path.name}): zone-planner against every shipped tuner, "
        f"{len(groups)} episodes a setting",
        "",
        "| setting | planner mean | (tuner, episode) above it | largest excess | seconds |",
        "|---|---|---|---|---|",
    ]
    for setting in procs:
        r = payload[setting]
        n = sum(v["episodes_beaten"] for v in r["tuners"].values())
        w = r["largest_excess"]
        lines.append(
            f"| {setting} | {r['planner_mean']:.2f} | {n} | {w['excess']:+.4f} "
            f"({w['tuner']}, episode {w['episode']}) | {r['seconds']:.0f} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(main())
