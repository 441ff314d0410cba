"""Benchmark tuning policies on a held-out scenario set of servo_env/ServoTuning-v1.

    servo-evaluate --scenarios test --out report/ \\
        --policies conventional,fixed,zone-table,zone-oracle,ppo:runs/NAME/model.zip
    servo-evaluate --policies last=runs/A/model.zip,best=runs/A/best/best_model.zip

Policies: a tuner registered in ``agents.common.registry`` by its name
(``conventional``, the reference configuration itself: zone margin 0 by the zone's
definition, not run; ``fixed``, ``zone-table``, ``zone-adaptive``, ``zone-mpc``,
``zone-oracle``, ``zone-oracle-mpc``, ``zone-planner``; a shipped learned tuner such as
``ppo`` or ``student-mpc`` stands for its five seeds, ``NAME.s1`` to ``NAME.s5``),
``ALGO:PATH``
for a saved SB3 model (``ppo``, ``sac``, ``recurrentppo``) of a run folder
(``agents/runs/model_set.py``; rl-zoo3's runs too), ``offline:FILE`` for an offline
tuner (``agents.learning.offline``), ``jax:FILE`` for a policy trained by
``agents.learning.jax_ppo`` (its ``policy.npz``, run in numpy), and
``NAME=POLICY`` to label any of these (``NAME=PATH`` takes the algorithm from the run), so
that two runs of one algorithm get two rows.  A saved model runs in the env options it was
trained with, under its run's frame stack and ``VecNormalize`` statistics (those saved with
that very model); ``--env-kwargs KEY:VALUE ...`` sets options for every policy (over a
run's own).  A relative PATH that is not found from the working directory is looked up in
the installed package (``agents/data/ppo/s1/model.zip``, the default, works anywhere).
``--scenarios`` is ``test`` (default), ``val`` or a scenario file.  Every policy runs the
same episodes: env ``i`` on scenario ``i``, seed ``EVAL_SEED + i`` (initial tuning, sensor
noise), through one loop.  ``--episodes START:STOP[:STEP]`` (or ``I,J,...``) runs only those
episodes of the set, each as in the whole run (its scenario, its seed, its row of
``episodes.csv``): a sample that reproduces the whole run's rows.

Every argument is checked before any policy runs and before ``--out`` is created (an
argparse message and exit code 2 otherwise); the files below are first removed from an
existing ``--out`` (no stale plot survives a run that does not draw it), then each is
written atomically.

Writes ``OUT/results.md`` and ``OUT/results.csv`` (per policy and group --
nominal oil, drifting oil, all: mean episode reward, time in zone %, mean zone
margin, gain advantage and peak margin dB, worst peak excess dB, set-point
travel, each with a 95 % confidence interval over episodes), with ``zone-planner``
and ``zone-table`` among the policies ``OUT/gap.csv`` (each policy's gap closed
between them), ``OUT/traces.png``
(one episode per policy) and ``OUT/tunings.png`` (the tunings chosen, over the
master graph); ``--no-figures`` writes the tables alone.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from agents.benchmark import figures, report
from agents.benchmark import notes as notes_of
from agents.benchmark.policy_specs import (
    SHIPPED,
    expand,
    learned_policy,
    make_policy,
    parse_spec,
    uses_of,
)
from agents.benchmark.report import base_name
from agents.benchmark.rollout import (
    conventional_metrics,
    episode_metrics,
    episode_seeds,
    make_eval_env,
    run_policy,
)
from agents.benchmark.seed_batch import SeedBatch, seed_groups
from agents.common import registry, scenario_sets
from agents.common.arguments import StoreDict, int_at_most, parse_episodes, writable_dir
from servo_env.common.fileio import remove_dead_temporaries

if TYPE_CHECKING:
    pass

OUTPUTS = (
    "results.md",
    "results.csv",
    "episodes.csv",
    "gap.csv",
    "traces.png",
    "tunings.png",
    "episodes.png",
)
# Past the scenario sets' 200 steps the final condition holds; 10^4 steps of 48 episodes
# keep the per-step records (speed and command at 16 samples a step) near 0.2 GB.
MAX_HORIZON = 10_000


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="servo-evaluate", description="Benchmark tuning policies on servo_env/ServoTuning-v1."
    )
    ap.add_argument(
        "--policies",
        default=f"conventional,fixed,zone-table,zone-adaptive,zone-oracle,zone-planner,ppo:{SHIPPED}",
        help=f"comma-separated: a registered tuner ({', '.join(registry.names())}), "
        "ALGO:PATH, NAME=POLICY or NAME=PATH (module docstring)",
    )
    ap.add_argument(
        "--sweep",
        action="append",
        default=[],
        metavar="DIR",
        help="add every finished trial of an agents.learning.sweep directory (its "
        "sweep.json), labelled HP_ENV.sSEED so that seeds pool per variant",
    )
    ap.add_argument("--scenarios", default="test", help="test, val or a scenario file")
    ap.add_argument("--out", default="report")
    ap.add_argument(
        "--horizon",
        type=int_at_most(MAX_HORIZON),
        default=200,
        help=f"steps per episode, at most {MAX_HORIZON} (1000 s of rig time)",
    )
    ap.add_argument("--episode", type=int, default=None, help="episode drawn in traces.png")
    ap.add_argument(
        "--episodes",
        default=None,
        metavar="START:STOP[:STEP]",
        help="run only these episodes of the set (or I,J,...), each with its own seed",
    )
    ap.add_argument(
        "--no-figures",
        action="store_true",
        help="write the tables (results.md, results.csv, episodes.csv) and no figure",
    )
    ap.add_argument(
        "--env-kwargs",
        nargs="+",
        action=StoreDict,
        default={},
        metavar="KEY:VALUE",
        help="env options for every policy, over a run's own (rl-zoo3's syntax)",
    )
    return ap


def check_env_options(kwargs: dict, scen) -> str | None:
    """Why a one-env env of scenarios ``scen`` cannot be built with ``kwargs``, or None."""
    from servo_env.envs.sb3 import ServoTuningVecEnv

    try:
        ServoTuningVecEnv(num_envs=1, scenarios=scen, **kwargs).close()
    except Exception as e:
        return f"{type(e).__name__}: {e}"
    return None


def sweep_items(root: Path) -> list[str]:
    """``--policies`` items for the finished trials of a sweep (``agents/learning/sweep.py``'s
    ``sweep.json``): ``HP_ENV.sSEED=ALGO:ROOT/RUN/model.zip``."""
    index = root / "sweep.json"
    if not index.is_file():
        raise ValueError("no sweep.json (is it an agents.learning.sweep directory?)")
    try:
        doc = json.loads(index.read_text())
        algo, trials = doc["algo"], doc["trials"]
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{index}: not a sweep index ({e})") from None
    out = []
    for t in trials:
        if t.get("status") != "ok":
            continue
        base = re.sub(r"[^A-Za-z0-9_+-]", "-", "_".join(map(str, t.get("labels") or [t["name"]])))
        out.append(f"{base}.s{int(t['seed'])}={algo}:{root / t['run'] / 'model.zip'}")
    if not out:
        raise ValueError(f"{index} lists no finished trial")
    return out


def _door(args, ap):
    """Every check of the module docstring; ``ap.error`` (exit 2) on the first failure."""
    from agents.runs import errors

    try:
        scen, groups = scenario_sets.load(args.scenarios)
    except Exception as e:
        ap.error(f"--scenarios {args.scenarios}: {type(e).__name__}: {e}")
    if args.episode is not None and not 0 <= args.episode < len(scen):
        ap.error(
            f"--episode {args.episode}: the scenario set has {len(scen)} episodes "
            f"(0-{len(scen) - 1})"
        )
    idx = list(range(len(scen)))
    if args.episodes is not None:
        try:
            idx = parse_episodes(args.episodes, len(scen))
        except ValueError as e:
            ap.error(f"--episodes: {e}")
        if args.episode is not None and args.episode not in idx:
            ap.error(f"--episode {args.episode} is not among --episodes {args.episodes}")
        scen, groups = [scen[i] for i in idx], [groups[i] for i in idx]
    items = [e for s in args.policies.split(",") if s.strip() for e in expand(s.strip())]
    for d in args.sweep:
        try:
            items += sweep_items(Path(d))
        except ValueError as e:
            ap.error(f"--sweep {d}: {e}")
    if not items:
        ap.error("--policies is empty")
    specs = []
    for item in items:
        try:
            specs.append(parse_spec(item))
        except ValueError as e:
            ap.error(f"--policies: {e}")
    labels = [s.label for s in specs]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        ap.error(
            f"--policies: label(s) {', '.join(dup)} given twice; name each as NAME=POLICY "
            f"(e.g. a=ppo:runs/A/model.zip,b=ppo:runs/B/model.zip)"
        )
    for sp in specs:
        if sp.kind == "offline":
            if not sp.saved_path().is_file():
                ap.error(f"--policies: {sp.label}: no offline tuner at {sp.path}")
            try:
                make_policy(sp, None)
            except ValueError as e:
                ap.error(f"--policies: {sp.label}: {e}")
        if sp.kind == "jax":
            if not sp.saved_path().is_file():
                ap.error(f"--policies: {sp.label}: no jax_ppo policy at {sp.path}")
            try:
                saved = make_policy(sp, None)
            except ValueError as e:
                ap.error(f"--policies: {sp.label}: {e}")
            sp.policy, sp.env_kwargs = saved, {**saved.env_kwargs, **args.env_kwargs}
            continue
        if sp.kind != "learned":
            sp.env_kwargs = dict(args.env_kwargs)
            continue
        if not sp.saved_path().is_file():
            ap.error(f"--policies: {sp.label}: no model at {sp.path}")
        try:
            policy = learned_policy(sp)
        except errors.RunError as e:
            ap.error(f"--policies: {sp.label}: {e}")
        sp.env_kwargs = {**policy.env_kwargs, **args.env_kwargs}
        if policy.caveat:
            print(f"note: {sp.label}: {policy.caveat}")
    for kw in {json.dumps(sp.env_kwargs, sort_keys=True) for sp in specs}:
        why = check_env_options(json.loads(kw), scen)  # the options, each scenario's envelope
        if why and check_env_options(json.loads(kw), scen[:1]):  # the options themselves
            ap.error(f"env options {kw}: {why}")
        if why:
            ap.error(f"--scenarios {scenario_sets.path_of(args.scenarios)}: {why}")
    for sp in specs:
        if sp.kind == "learned":
            try:
                learned_policy(sp).wrap(make_eval_env(scen[:1], args.horizon, sp.env_kwargs))
            except Exception as e:
                ap.error(f"--policies: {sp.label}: its run's wrappers do not fit the env: {e}")
        if sp.kind in ("offline", "jax"):
            width = make_eval_env(scen[:1], args.horizon, sp.env_kwargs).observation_space.shape
            try:
                make_policy(sp, None).check_frame(int(width[-1]))
            except ValueError as e:
                ap.error(f"--policies: {sp.label}: {sp.path}: {e}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        ap.error(f"--out: {out} exists and is not a folder")
    why = writable_dir(out)
    if why:
        ap.error(f"--out: {why}")
    return scen, groups, specs, out, idx


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    scen, groups, specs, out, idx = _door(args, ap)
    out.mkdir(parents=True, exist_ok=True)
    for name in OUTPUTS:
        (out / name).unlink(missing_ok=True)
        remove_dead_temporaries(out / name)  # of an evaluation that was killed
    metrics, recs, notes, seconds = {}, {}, [], {}
    n = len(scen)
    for group in seed_groups(specs):
        sp = group[0]
        if sp.kind == "conventional":
            metrics[sp.label] = conventional_metrics(n)
            continue
        t0 = time.perf_counter()
        venv = make_eval_env(scen * len(group), args.horizon, sp.env_kwargs)
        pol = (
            make_policy(sp, venv)
            if len(group) == 1
            else SeedBatch([make_policy(g, venv) for g in group], n)
        )
        desc = sp.label if len(group) == 1 else f"{sp.label}-{group[-1].label}"
        both = run_policy(pol, venv, args.horizon, desc=desc, seeds=episode_seeds(idx))
        each = round((time.perf_counter() - t0) / len(group), 1)
        for j, g in enumerate(group):
            name = g.label
            rec = {k: v[j * n : (j + 1) * n] for k, v in both.items()}
            seconds[name] = each
            print(
                f"{name}: {seconds[name]} s, mean episode reward "
                f"{rec['reward'].sum(axis=1).mean():.2f}, time in zone "
                f"{100 * np.nanmean(rec['in_zone']):.1f} %"
            )
            recs[name] = rec
            metrics[name] = episode_metrics(rec)
            notes += notes_of.policy_notes(name, rec, venv.config.x0_range[1])
    notes += notes_of.spec_notes(specs)
    if args.env_kwargs:
        notes.append(f"env options of every policy: {json.dumps(args.env_kwargs)}")
    notes.append("seconds per policy: " + json.dumps(seconds))
    context = notes_of.context(args.scenarios, args.horizon, args.env_kwargs, scen, groups)
    if args.episodes is not None:
        context.append(
            f"**Sample**: episodes `{args.episodes}` of the set ({len(idx)} of them), each "
            "with its own scenario and seed, as in a run of the whole set."
        )
    tracks = {base_name(sp.label): uses_of(sp) for sp in specs}
    report.write(out, metrics, groups, notes, context, episodes=idx, tracks=tracks)
    if not args.no_figures:
        figures.plot_episodes(metrics, groups, out / "episodes.png")
        if recs:
            drift = groups.index("drift") if "drift" in groups else 0
            ep = idx.index(args.episode) if args.episode is not None else drift
            figures.plot_traces(recs, ep, out / "traces.png", 0.1)
            figures.plot_tunings(recs, out / "tunings.png")
    print((out / "results.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
