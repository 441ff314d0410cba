"""How ``track-planner``'s beam and refinement bound ServoTracking's tuners.

    .venv/bin/python bench/bench_track_bound.py [--setting spread] [--episodes 48]

Runs ``track-planner`` variants -- 1, 2, 4 and 8 branches over the grid alone; 4 with
the step-by-step refinement passes; with the open line's beam as well; and the shipped
planner, which adds the segments scored to the horizon -- on the tracking benchmark's test
episodes of ``--setting`` (``ideal``, ``rig`` or ``spread``: ``make run``'s three), and
compares each with every tuner's rows of the snapshot's episodes
(``docs/data/tracking[_SETTING]_episodes.csv``; a learned tuner's seeds each).  Per
variant: its mean return, the episodes on which some tuner of the new circuit beats it,
the largest margin (``max_by``; ``least_lead`` is its negative: the planner's smallest
lead over an episode's best tuner), and the seconds of its run, one process, one
thread, the variants in turn.  Writes ``bench/results/track_bound.json``
(``variants.NAME`` per variant); the closed-loop page reads it.
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from pathlib import Path

import numpy as np
from _report import write_result

from agents.common.settings import TRACKING, tracking_options

ROOT = Path(__file__).resolve().parent.parent
NOT_BOUNDED = ("conventional", "step-oracle", "track-planner", "held-hindsight")


def variants() -> dict[str, dict]:
    """``{name: TrackPlanner keywords}``: the grid's beams alone, then the stages added."""
    from agents.baselines.track_planner import BEAM, REFINE

    alone = {"refine": (), "relief_levels": 0, "segments": ()}
    grid = {f"beam{k}": {"beam": k, **alone} for k in (1, 2, 4, 8)}
    return {
        **grid,
        f"beam{BEAM}_refined": {**alone, "beam": BEAM, "refine": REFINE},
        f"beam{BEAM}_refined_line": {"beam": BEAM, "refine": REFINE, "segments": ()},
        "shipped": {},
    }


def best_causal(setting: str, episodes: int) -> np.ndarray:
    """Per episode, the best return of any tuner of the new circuit (any seed) in the snapshot."""
    name = "tracking_episodes.csv" if setting == "ideal" else f"tracking_{setting}_episodes.csv"
    best = np.full(episodes, -np.inf)
    with (ROOT / "docs" / "data" / name).open(newline="") as f:
        for r in csv.DictReader(f):
            e = int(r["episode"])
            if r["tuner"] not in NOT_BOUNDED and e < episodes:
                best[e] = max(best[e], float(r["return"]))
    return best


def main(argv=None) -> int:
    """Run the variants, write ``track_bound.json``; 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--setting", choices=tuple(TRACKING), default="spread")
    ap.add_argument("--episodes", type=int, default=48)
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from agents.baselines.track_planner import TrackPlanner
    from agents.common.tracking_episodes import TEST_SEED0, run_tuner

    seeds = range(TEST_SEED0, TEST_SEED0 + args.episodes)
    best = best_causal(args.setting, args.episodes)
    out = {}
    for name, kwargs in variants().items():
        planner = TrackPlanner(**kwargs)
        t0 = time.perf_counter()
        ret = run_tuner(planner, seeds, tracking_options(args.setting))["return"]
        seconds = time.perf_counter() - t0
        by = best - ret
        out[name] = {
            "beam": planner.beam,
            "refine": list(planner.refine),
            "relief_levels": planner.relief_levels,
            "segments": [list(g) for g in planner.segments],
            "mean_return": float(ret.mean()),
            "episodes_beaten": int((by > 0).sum()),
            "max_by": float(by.max()),
            "least_lead": float(-by.max()),
            "seconds": round(seconds, 1),
        }
        print(name, out[name], flush=True)
    write_result(
        "track_bound",
        {"setting": args.setting, "episodes": args.episodes, "variants": out},
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
