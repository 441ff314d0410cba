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
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from agents.benchmark import figures, report
from agents.benchmark import notes as notes_of
from agents.benchmark.report import base_name
from agents.benchmark.seed_batch import SeedBatch, seed_groups
from agents.common import registry, scenario_sets
from agents.common.arguments import StoreDict, int_at_most, parse_episodes, writable_dir
from agents.common.metrics import domain_metrics
from agents.common.paths import PACKAGE_ROOT
from agents.common.registry import ALGOS, BASELINES
from servo_env.common.fileio import remove_dead_temporaries
from servo_env.envs.interface import INFO_CONDITION, info_calibrations, info_conditions

if TYPE_CHECKING:
    from agents.learning.jax_policy import JaxPolicy
    from agents.learning.offline import OfflinePolicy
    from agents.learning.rl import LearnedPolicy

EVAL_SEED = 2026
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
SHIPPED = "agents/data/ppo/s1/model.zip"  # resolved from the package (``find_path``)
LABEL = re.compile(r"^[A-Za-z0-9_.+-]+$")


@dataclass
class Spec:
    """One ``--policies`` item: a baseline or a saved model, under its row label."""

    label: str
    kind: str  # a baseline's name, or "learned"
    algo: str | None = None
    path: Path | None = None
    policy: LearnedPolicy | OfflinePolicy | JaxPolicy | None = None  # loaded at the door
    env_kwargs: dict = field(default_factory=dict)

    def saved_path(self) -> Path:
        """The saved policy's path (a ``learned`` or ``offline`` spec's: ``parse_spec`` sets it)."""
        if self.path is None:
            raise ValueError(f"{self.label}: a {self.kind!r} policy without a path")
        return self.path


def uses_of(spec: Spec) -> str:
    """What ``spec``'s tuner uses when it runs (``registry.USES``): its track.

    A registered tuner's (or its seeds') is the registry's; a saved model that corrects a
    base tuner (a residual run) uses the model, any other saved model the observations.
    """
    for name in (spec.kind, base_name(spec.label)):
        if name in registry.names():
            return registry.spec(name).uses
    checked = getattr(spec.policy, "checked", None)  # a LearnedPolicy's run
    if spec.kind == "learned" and checked is not None and checked.info.resolved.residual:
        return "model"
    return "observations"


def find_path(text: str) -> Path:
    """``text`` from the working directory, else from the installed package (so the
    shipped policy's relative path works from anywhere); ``.zip`` may be left out."""
    p = Path(text)
    for cand in (p, PACKAGE_ROOT / p) if not p.is_absolute() else (p,):
        for c in (cand, cand.with_name(cand.name + ".zip")):
            if c.is_file():
                return c
        if cand.is_dir() and (cand / "model.zip").is_file():
            return cand / "model.zip"
    return p


def parse_spec(item: str) -> Spec:
    """``NAME=POLICY`` / ``POLICY``, POLICY a baseline, ``ALGO:PATH`` or (named) ``PATH``;
    ``ValueError`` with the reason."""
    label: str | None
    label, eq, rest = item.partition("=")
    if not eq:
        label, rest = None, item
    elif not LABEL.match(label):
        raise ValueError(f"{item!r}: label {label!r} may hold only letters, digits and _.+-")
    if rest in BASELINES:
        return Spec(label or rest, rest)
    algo, colon, path = rest.partition(":")
    if colon and algo in ("offline", "jax") and path:
        return Spec(label or algo, algo, None, find_path(path))
    if colon and algo in ALGOS and path:
        return Spec(label or algo, "learned", algo, find_path(path))
    if label and rest and not colon:
        return Spec(label, "learned", None, find_path(rest))
    raise ValueError(
        f"unknown policy {item!r}: use {', '.join(BASELINES)}, ALGO:PATH with "
        f"ALGO in {ALGOS}, offline:FILE (agents.learning.offline), jax:FILE "
        "(agents.learning.jax_ppo), or NAME=POLICY / NAME=PATH"
    )


def make_policy(spec, venv):
    """The policy object for a :class:`Spec` (or a spec string) on ``venv``.

    A baseline is made by the registry (``agents.common.registry.make``).
    """
    if isinstance(spec, str):
        spec = parse_spec(spec)
    if spec.kind in BASELINES:
        return registry.make(spec.kind, venv)
    if spec.kind == "offline":
        from agents.learning.offline import OfflinePolicy

        if spec.policy is None:
            spec.policy = OfflinePolicy.load(spec.path)
        return OfflinePolicy(spec.policy.saved, spec.path)  # a fresh frame stack per run
    if spec.kind == "jax":
        from agents.learning.jax_policy import JaxPolicy

        return JaxPolicy.load(spec.path)  # a fresh frame stack per run
    return learned_policy(spec)


def learned_policy(spec: Spec) -> LearnedPolicy:
    """A ``learned`` spec's saved model, loaded on first use (``RunError`` if it does not load)."""
    from agents.learning.rl import LearnedPolicy

    if spec.policy is None:
        spec.policy = LearnedPolicy.load(spec.path, spec.algo)
    if not isinstance(spec.policy, LearnedPolicy):
        raise TypeError(f"{spec.label}: holds {type(spec.policy).__name__}, not a learned policy")
    return spec.policy


def expand(item: str) -> list[str]:
    """A registered learned tuner's name as its shipped seeds, ``NAME.sK=ALGO:PATH``.

    Any other ``--policies`` item is returned as it is.
    """
    if item in registry.names(learned=True):
        s = registry.spec(item)
        return [f"{item}.s{k}={s.algo}:{path}" for k, path in enumerate(s.runs, 1)]
    return [item]


def make_eval_env(scenarios, horizon: int, env_kwargs: dict | None = None):
    """The vector env of the benchmark: env ``i`` runs scenario ``i`` for ``horizon`` steps."""
    from servo_env.envs.sb3 import ServoTuningVecEnv

    return ServoTuningVecEnv(
        num_envs=len(scenarios),
        max_episode_steps=horizon,
        scenarios=scenarios,
        **(env_kwargs or {}),
    )


def episode_seeds(episodes) -> np.ndarray:
    """The seeds of a set's episodes ``episodes`` (indices): ``EVAL_SEED + j`` for episode ``j``."""
    return EVAL_SEED + np.asarray(list(episodes), np.int64)


def run_policy(
    policy,
    venv,
    horizon: int,
    desc: str | None = None,
    episodes: int | None = None,
    seeds=None,
) -> dict:
    """Run ``policy`` on ``venv`` (``make_eval_env``) for ``horizon`` steps from a fresh reset;
    per-step arrays ``(n, horizon)``.  A learned policy steps ``venv`` through its run's
    wrappers (``LearnedPolicy.wrap``); the records come from the raw env beneath.
    ``desc``: label of a progress bar over the steps (None: no bar).  ``episodes``: the
    number of distinct episodes when ``venv`` holds several blocks of them (a
    :class:`~agents.benchmark.seed_batch.SeedBatch`), or ``seeds``: the distinct
    episodes' seeds (default ``EVAL_SEED + j`` for episode ``j``; :func:`episode_seeds`
    for a sample of a set's episodes), their number the episodes'.  Env ``i`` is seeded
    ``seeds[i % episodes]``."""
    from tqdm.auto import tqdm

    n = venv.num_envs
    wrap = getattr(policy, "wrap", None)
    env = wrap(venv) if wrap else venv
    seeds = episode_seeds(range(episodes or n)) if seeds is None else np.asarray(seeds)
    venv.seed([int(seeds[i % len(seeds)]) for i in range(n)])
    venv.set_options([{"scenario": i} for i in range(n)])
    obs = env.reset()
    observe = getattr(policy, "observe_infos", None)
    if observe:
        observe(venv.reset_infos)
    keys = (
        "reward",
        "in_zone",
        "zone_margin_db",
        "gain_advantage_db",
        "peak_margin_db",
        "travel",
        "x0",
        "p_r",
        "v_off",
        "v_amp",
        "t_l",
        "temperature",
        "est_v_off",
        "est_v_amp",
        "est_t_l",
        "est_temperature",
    )
    rec = {k: np.full((n, horizon), np.nan) for k in keys}
    rec["phi"] = np.zeros((n, horizon, venv.config.n_samples))
    rec["cmd"] = np.zeros((n, horizon, venv.config.n_samples))
    starts = np.ones(n, dtype=bool)
    state = None
    for k in tqdm(range(horizon), desc=desc, leave=False, disable=desc is None):
        act, state = policy.predict(obs, state=state, episode_start=starts, deterministic=True)
        est = getattr(policy, "last_estimate", None)
        obs, reward, dones, infos = env.step(act)
        starts = dones
        rec["reward"][:, k] = reward
        for name in ("in_zone", "zone_margin_db", "gain_advantage_db", "peak_margin_db", "travel"):
            rec[name][:, k] = [i[name] for i in infos]
        for name in ("x0", "p_r"):
            rec[name][:, k] = [i["tuning"][name] for i in infos]
        cond = info_conditions(infos)
        for j, name in enumerate(INFO_CONDITION):
            rec[name][:, k] = cond[:, j]
        if est is not None and "t_l" in est and not getattr(policy, "oracle", False):
            for name in INFO_CONDITION:
                if name in est:
                    rec[f"est_{name}"][:, k] = est[name]
        calib = info_calibrations(infos)
        if calib is not None:  # a plant spread: the valves' factors, and any estimate
            for j, name in enumerate(("k_x", "k_p")):
                rec.setdefault(name, np.full((n, horizon), np.nan))[:, k] = calib[:, j]
                if est is not None and name in est:
                    rec.setdefault(f"est_{name}", np.full((n, horizon), np.nan))[:, k] = est[name]
        core = venv.core
        rec["phi"][:, k] = core.readings[:, :, 0]
        rec["cmd"][:, k] = core.cmd
        if observe:
            observe(infos)
    return rec


def episode_metrics(rec: dict) -> dict:
    """Per-episode metrics (arrays ``(n,)``)."""
    return {
        "episode_reward": rec["reward"].sum(axis=1),
        **domain_metrics(
            rec["in_zone"],
            rec["zone_margin_db"],
            rec["gain_advantage_db"],
            rec["peak_margin_db"],
            rec["travel"],
            axis=1,
        ),
    }


def conventional_metrics(n: int) -> dict:
    """The reference itself: on the zone's boundary by definition (``G = G_c``, ``P = P_c``)."""
    z = np.zeros(n)
    return {
        "episode_reward": z,
        "time_in_zone_pct": np.full(n, 100.0),
        "zone_margin_db": z,
        "gain_advantage_db": z,
        "peak_margin_db": z,
        "worst_peak_excess_db": z,
        "travel": z,
    }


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
