"""``python -m agents.datasets``: Minari datasets of every tuner, ideal and realistic.

Each dataset is one tuner over the same episodes of the training distribution (random
scenarios, episode ``i`` seeded ``SEED + i``: the datasets are paired), in one setting:

=========================================== ======================================
id                                          tuner
=========================================== ======================================
``servo_env/ServoTuning/oracle-v0``          ``zone-oracle`` (knows the condition)
``servo_env/ServoTuning/zone-adaptive-v0``   the on-line computer
``servo_env/ServoTuning/zone-table-v0``      the nominal zone table
``servo_env/ServoTuning/student-mpc-v0``     ``student-mpc``, seed 1 (the best learned
                                             tuner of the benchmark)
``servo_env/ServoTuning/random-v0``          uniform random actions
``servo_env/ServoTuning/realistic/NAME-v0``  the same in the realistic setting (rig
                                             sensors, motorised set-points, relief
                                             sag); its learned tuner is ``ppo-rig``, seed 1
=========================================== ======================================

The files go under ``--out`` (Minari's ``MINARI_DATASETS_PATH``); ``DIR/datasets.json``
lists each dataset's episodes, steps, build seconds, mean return and time in zone.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agents.common import registry
from agents.common.paths import PACKAGE_ROOT
from agents.common.settings import options
from servo_env import ENV_ID, __version__
from servo_env.common.fileio import atomic_write_text

SEED = 5_000_000  # episode i: env seed SEED + i (training seeds are small; sets 7e6 and 9e6)
REALISTIC = options("realistic")
NAMESPACE = "servo_env/ServoTuning"


@dataclass(frozen=True)
class DatasetSpec:
    """One dataset: its name, the tuner (a benchmark policy spec) and the env options."""

    name: str
    policy: str
    env_kwargs: dict = field(default_factory=dict)
    setting: str = "ideal"

    @property
    def dataset_id(self) -> str:
        """Minari's id: ``servo_env/ServoTuning[/realistic]/NAME-v0``."""
        ns = NAMESPACE if self.setting == "ideal" else f"{NAMESPACE}/{self.setting}"
        return f"{ns}/{self.name}-v0"


def _seed1(name: str) -> str:
    """The benchmark spec of the registered learned tuner ``name``'s first shipped seed."""
    s = registry.spec(name)
    return f"{name}={s.algo}:{PACKAGE_ROOT / s.runs[0]}"


def _specs() -> list[DatasetSpec]:
    base = [("oracle", "zone-oracle"), ("zone-adaptive", "zone-adaptive")]
    base += [("zone-table", "zone-table"), ("random", "random")]
    out = [DatasetSpec(n, p) for n, p in [*base, ("student-mpc", _seed1("student-mpc"))]]
    out += [
        DatasetSpec(n, p, REALISTIC, "realistic")
        for n, p in [*base, ("ppo-rig", _seed1("ppo-rig"))]
    ]
    return out


SPECS = {s.dataset_id: s for s in _specs()}


def _commit() -> str:
    """The checkout's commit, or ``unknown`` (an installed wheel has no git)."""
    git = shutil.which("git")
    if git is None:
        return "unknown"
    try:
        return subprocess.run(  # noqa: S603 (git, by its full path, on fixed arguments)
            [git, "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def description(spec: DatasetSpec, episodes: int) -> str:
    """The dataset's description: what a reader needs to reproduce and use it."""
    return (
        f"{episodes} episodes of the {spec.policy.split('=')[0]} tuner on {ENV_ID} "
        f"({spec.setting} setting; env options {json.dumps(spec.env_kwargs)}), each 200 "
        f"steps of 0.1 s, scenarios drawn from the env's training distribution; episode i "
        f"is the env reset with seed {SEED} + i, so all datasets of a setting hold the same "
        f"episodes. Step infos hold the true condition (condition_*), the applied tuning "
        f"(tuning_*) and the zone margins. Policy spec: {spec.policy}. servo-tune "
        f"{__version__} ({_commit()}), built by python -m agents.datasets."
    )


def build(spec: DatasetSpec, episodes: int, *, batch: int = 64, progress: bool = True) -> dict:
    """Collect ``episodes`` of ``spec``'s tuner and write them as a Minari dataset.

    Returns its summary (id, episodes, steps, seconds, mean return, time in zone).
    """
    import gymnasium as gym
    import minari
    from tqdm.auto import tqdm

    from agents.datasets.collect import collect_batch

    t0 = time.perf_counter()
    buffers = []
    sizes = [min(batch, episodes - i) for i in range(0, episodes, batch)]
    starts = np.cumsum([0, *sizes[:-1]])
    bar = tqdm(total=episodes, desc=spec.dataset_id, unit="ep", disable=not progress)
    for first, n in zip(starts, sizes, strict=True):
        b = collect_batch(spec.policy, n, SEED + int(first), spec.env_kwargs, first_id=int(first))
        buffers += b.buffers
        bar.update(n)
    bar.close()
    env = gym.make(ENV_ID, **spec.env_kwargs)
    minari.create_dataset_from_buffers(
        spec.dataset_id,
        buffers,
        env=env,
        eval_env=env,
        algorithm_name=spec.policy.split("=")[0],
        author="servo-tune",
        author_email="servo-tune@users.noreply.github.com",
        code_permalink=f"servo-tune {__version__} ({_commit()}): agents/datasets/build.py",
        description=description(spec, episodes),
        requirements=[f"servo-tune=={__version__}"],
        data_format="arrow",
    )
    returns = [float(np.sum(b.rewards)) for b in buffers]
    in_zone = [float(np.mean(b.infos["in_zone"][1:])) for b in buffers]
    return {
        "id": spec.dataset_id,
        "policy": spec.policy,
        "setting": spec.setting,
        "env_kwargs": spec.env_kwargs,
        "episodes": episodes,
        "steps": episodes * len(buffers[0].rewards),
        "seconds": round(time.perf_counter() - t0, 1),
        "mean_return": round(float(np.mean(returns)), 4),
        "time_in_zone_pct": round(100 * float(np.mean(in_zone)), 2),
    }


def read_summary(path: Path) -> dict:
    """``datasets.json``'s rows by id (``{}`` if there is none); ``ValueError`` if malformed."""
    if not path.exists():
        return {}
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise ValueError(f"{path} is not a datasets summary ({type(e).__name__}: {e})") from None
    if not isinstance(summary, dict) or not all(isinstance(v, dict) for v in summary.values()):
        raise ValueError(f"{path} is not a datasets summary (an object of rows by dataset id)")
    return summary


def main(argv=None) -> int:
    """Build the datasets asked for into ``--out``; print and write their summary; 0.

    Every argument and ``OUT/datasets.json`` are checked before any build (exit code 2).
    Each dataset is built in a staging folder beside its place and renamed into it when
    complete (``agents.datasets.staging``); ``datasets.json`` is rewritten atomically after
    each.  A killed build leaves the old dataset; the next run removes its leftovers.
    """
    from agents.common.arguments import int_at_most, writable_dir
    from agents.datasets import staging

    ap = argparse.ArgumentParser(prog="python -m agents.datasets", description=__doc__)
    ap.add_argument("--out", required=True, help="datasets root (MINARI_DATASETS_PATH)")
    ap.add_argument(
        "--episodes", type=int_at_most(100_000), default=1000, help="per dataset (default 1000)"
    )
    ap.add_argument(
        "--only",
        default=None,
        help=f"comma-separated ids or names; default all: {', '.join(SPECS)}",
    )
    ap.add_argument("--batch", type=int_at_most(1024), default=64, help="envs stepped together")
    ap.add_argument(
        "--overwrite",
        action="store_true",
        help="replace datasets that exist (each only by a complete new one)",
    )
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    chosen = list(SPECS.values())
    if args.only is not None:
        want = [w.strip() for w in args.only.split(",") if w.strip()]
        if not want:
            ap.error(f"--only names no dataset ({args.only!r}); known: {', '.join(SPECS)}")
        by_name: dict[str, DatasetSpec] = {}
        for s in SPECS.values():
            by_name.setdefault(s.name if s.setting == "ideal" else f"realistic/{s.name}", s)
        unknown = [w for w in want if w not in SPECS and w not in by_name]
        if unknown:
            ap.error(
                f"--only: unknown {', '.join(unknown)}; known: {', '.join(SPECS)} "
                f"(or names: {', '.join(by_name)})"
            )
        picked = [SPECS.get(w) or by_name[w] for w in want]
        chosen = list({s.dataset_id: s for s in picked}.values())  # each once
    out = Path(args.out)
    if why := writable_dir(out):
        ap.error(f"--out: {why}")
    summary_path = out / "datasets.json"
    try:
        summary = read_summary(summary_path)
    except ValueError as e:
        ap.error(f"--out: {e}; move it away or fix it")
    for line in staging.remove_leftovers(out):
        print(line)
    existing = [s.dataset_id for s in chosen if (out / s.dataset_id).exists()]
    if existing and not args.overwrite:
        ap.error(f"--out: {', '.join(existing)} exist in {out}; pass --overwrite to replace")
    out.mkdir(parents=True, exist_ok=True)
    try:
        for s in chosen:
            with staging.staged(out, s.dataset_id) as stage:
                os.environ["MINARI_DATASETS_PATH"] = str(stage.path.resolve())
                row = build(s, args.episodes, batch=args.batch, progress=not args.no_progress)
                staging.install(stage)
            summary[s.dataset_id] = row
            atomic_write_text(summary_path, json.dumps(summary, indent=1))
            print(
                f"{row['id']}: {row['episodes']} episodes, {row['steps']} steps in "
                f"{row['seconds']} s; mean return {row['mean_return']:.2f}, time in zone "
                f"{row['time_in_zone_pct']:.1f} %"
            )
    finally:
        os.environ["MINARI_DATASETS_PATH"] = str(out.resolve())  # where the datasets are
    return 0
