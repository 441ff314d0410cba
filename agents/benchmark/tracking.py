"""``python -m agents.benchmark.tracking``: the tuners of ServoTracking-v0 on held-out episodes.

Every tuner runs the same ``--episodes`` test episodes (env seeds ``TEST_SEED0 + i``,
disjoint from training's and validation's: ``agents.common.tracking_episodes``), in
one vector env per tuner, ``--sensors`` ideal or the rig's, ``--plant-spread`` none or
the rig's (``servo_env.envs.spread``: valves that are not their dials).  Per episode: the return
(sum of the measured-error reward), the mean normalised tracking error measured and
true.  The tuners: the conventional loop, ``fixed``, ``best-fixed``, the settling
tables (``agents.baselines.tracking``), every ``--learned`` policy (default: the five
shipped PPO seeds, pooled as one tuner ``ppo-tracking``), and three yardsticks:
``track-planner``, the bound (``agents.baselines.track_planner``: a beam search over
the whole episode from the true state), ``step-oracle`` (each step the grid tuning of
best next-interval reward, simulated from the true state: clairvoyant one step ahead;
the planner's branch 0) and ``held-hindsight`` (per episode, the best return of any
held tuning of the grid on that very episode; a time-varying tuner may beat it).

Reported: per tuner the IQM and mean of the return with 95 % stratified-bootstrap
intervals (rliable, ``agents.benchmark.stats.aggregate``; a pooled learned tuner is
``(seeds, episodes)``); the **gap closed**, ``(R - R_best-fixed) / (R_track-planner -
R_best-fixed)`` of the mean returns; paired comparisons on the same episodes
against the conventional loop, ``best-fixed``, ``step-model`` (the best model-based tuner) and
``step-oracle``, and of each learned tuner against the learned ones before it (mean
difference with a 95 % bootstrap interval, Wilcoxon signed-rank p, probability of
improvement); and the
bound's check, every episode (of every seed) on which a tuner of the new circuit
beats ``track-planner``.  Writes ``episodes.csv``, ``results.csv``, ``results.md``,
``pairs.json``, ``bound.json``, ``returns.png`` and
(when the learned runs kept their TensorBoard events) ``validation.png``, their
validation return over training beside best-fixed's, into ``--out`` (``--no-figures``:
the tables alone).  ``--episodes N`` runs the first ``N``: each episode's rows are those of
any longer run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.baselines.tracking import best_fixed_scored, grid_records
from agents.benchmark.figures import colour_map, save_figure
from agents.benchmark.report import base_name, csv_text
from agents.benchmark.stats import aggregate, paired
from agents.common import registry
from agents.common.tracking_episodes import (
    HORIZON,
    TEST_SEED0,
    run_policy,
    run_tuner,
)
from servo_env.common.fileio import atomic_write_text

SEED0 = TEST_SEED0


def shipped_learned(setting: str = "ideal") -> str:
    """``--learned``'s default: the shipped seeds of each learned tuner run in ``setting``.

    ``ppo-tracking`` (agents/data/ppo_tracking/, docs/closed_loop.md) everywhere;
    ``ppo-tracking-spread``, trained across the plant spread, where the spread is on.
    Each run's model of best validation return.
    """
    names = [
        n
        for n in registry.names(registry.TRACKING, learned=True)
        if registry.spec(n, registry.TRACKING).setting in ("ideal", setting)
    ]
    return ",".join(
        f"{n}.s{k}={path}"
        for n in names
        for k, path in enumerate(registry.spec(n, registry.TRACKING).runs, 1)
    )


LEARNED = shipped_learned()
YARDSTICK = "step-oracle"
PLANNER = "track-planner"
HINDSIGHT = "held-hindsight"
PRIVILEGED = (PLANNER, YARDSTICK, HINDSIGHT)
# Not a tuning of the new circuit, so not bounded by the planner of its tunings.
OTHER_PLANT = "conventional"


def run(tuner, episodes: int, env_kwargs: dict) -> dict[str, np.ndarray]:
    """Per-episode return and mean errors of ``tuner`` over the test episodes."""
    return run_tuner(tuner, range(SEED0, SEED0 + episodes), env_kwargs)


def tuners(eps: float, env_kwargs: dict, best=None) -> dict:
    """The benchmark's non-learned tuners: name -> (tuner, extra env options).

    Each made by the registry (``agents.common.registry``); ``best``: the best-fixed
    tuning if already found (``best_fixed_scored``).
    """
    args = {"best-fixed": (env_kwargs,), "settling-table": (eps,)}
    out = {}
    for name in registry.names(registry.TRACKING, learned=False):
        s = registry.spec(name, registry.TRACKING)
        if s.entry_point is None:
            continue  # held-hindsight: computed from the grid's records (hindsight)
        if name == "best-fixed" and best is not None:
            out[name] = (best, dict(s.env_kwargs))
            continue
        tuner = registry.make(name, *args.get(name, ()), env_id=registry.TRACKING)
        out[name] = (tuner, dict(s.env_kwargs))
    return out


def learned(spec: str, episodes: int, env_kwargs: dict) -> dict[str, dict[str, np.ndarray]]:
    """``NAME=PATH,...`` run on the test episodes; names ``X.sK`` pool into ``X``.

    A PATH is a PPO model (``agents.learning.tracking``'s) or a ``step-student`` run's
    ``model.npz`` (``agents.learning.step_student``).  A pooled tuner's arrays are
    ``(seeds, episodes)``.
    """
    from agents.learning.rl import LearnedPolicy
    from agents.learning.step_student import WEIGHTS, StepStudent
    from servo_env import TRACKING_ID

    runs: dict[str, list] = {}
    for item in filter(None, spec.split(",")):
        name, _, path = item.partition("=")
        if Path(path).name == WEIGHTS:  # a step-student run: a tuner of run_tuner
            rec = run_tuner(StepStudent.load(path), range(SEED0, SEED0 + episodes), env_kwargs)
        else:
            pol = LearnedPolicy.load(path, "ppo", env_id=TRACKING_ID)
            rec = run_policy(pol, SEED0, episodes, env_kwargs)
        print(f"{name}: mean return {rec['return'].mean():.1f}")
        runs.setdefault(base_name(name), []).append(rec)
    return {k: {q: np.stack([r[q] for r in v]) for q in v[0]} for k, v in runs.items()}


def hindsight(episodes: int, env_kwargs: dict) -> dict[str, np.ndarray]:
    """Per test episode, the record of the grid's held tuning with the best return there."""
    recs = grid_records(range(SEED0, SEED0 + episodes), env_kwargs)
    best = recs["return"].argmax(axis=0)
    return {k: v[best, np.arange(episodes)] for k, v in recs.items()}


def gap_closed(res: dict) -> dict[str, float]:
    """``(R - R_best-fixed) / (R_track-planner - R_best-fixed)`` of the mean returns, per tuner."""
    lo = float(np.mean(res["best-fixed"]["return"]))
    hi = float(np.mean(res[PLANNER]["return"]))
    return {k: (float(np.mean(v["return"])) - lo) / (hi - lo) for k, v in res.items()}


def markdown(res: dict, stats: dict, pairs: dict, setting: str, n: int) -> str:
    """The report: definitions, per-tuner table, paired table."""
    gap = gap_closed(res)
    lines = [
        f"# servo_env/ServoTracking-v0 benchmark ({setting})",
        "",
        f"{n} test episodes (env seeds {SEED0} + i), {HORIZON} steps of 0.1 s each, the "
        "velocity loop at eps 1, the scenarios' steps, square waves and sines as references.",
        "**return**: the episode's sum of rewards, each step "
        "`-mean|v_i - phi_meas| / 0.01 - 0.1 travel` (higher is better; -1 a step is a mean "
        "error of 1 % of full speed).  **error**: the episode's mean of "
        "`mean|v_i - phi| / 0.01`, measured (the tachometer through the sensor model) and "
        "true.  **gap closed**: `(R - R_best-fixed) / (R_track-planner - R_best-fixed)` "
        "of the mean returns.  IQM: interquartile mean; intervals: 95 % stratified "
        "bootstrap, over seeds x episodes for a learned tuner.  "
        "Yardsticks, not tuners: `track-planner`, the bound, plans the whole episode "
        "from the true state by a beam search over the grid's tunings; `step-oracle` "
        "simulates every grid tuning over the "
        "coming interval from the true state and applies the best (clairvoyant one "
        "step ahead); `held-hindsight` takes, per episode, the grid's best held tuning "
        "on that episode.",
        "",
        "## Per tuner",
        "",
        "| tuner | runs | return IQM [95 % CI] | return mean [95 % CI] | gap closed | "
        "error measured | error true |",
        "|---|---|---|---|---|---|---|",
    ]
    for k, s in stats.items():
        runs = np.atleast_2d(res[k]["return"]).shape[0]
        lines.append(
            f"| {k} | {runs} | {s['iqm']:.1f} [{s['iqm_lo']:.1f}, {s['iqm_hi']:.1f}] | "
            f"{s['mean']:.1f} [{s['mean_lo']:.1f}, {s['mean_hi']:.1f}] | {gap[k]:.2f} | "
            f"{res[k]['error'].mean():.3f} | {res[k]['error_true'].mean():.3f} |"
        )
    lines += [
        "",
        "## Paired comparisons",
        "",
        "On the same episodes: return of the tuner minus the other's; a learned "
        "tuner's return per episode is its seeds' mean.",
        "",
        "| tuner | against | mean diff [95 % CI] | Wilcoxon p | P(better) | wins/ties/losses |",
        "|---|---|---|---|---|---|",
    ]
    for (a, b), p in pairs.items():
        lines.append(
            f"| {a} | {b} | {p['diff']:.1f} [{p['diff_lo']:.1f}, {p['diff_hi']:.1f}] | "
            f"{p['p_wilcoxon']:.2g} | {p['prob_improvement']:.2f} | "
            f"{p['wins']}/{p['ties']}/{p['losses']} |"
        )
    lines += ["", "## The bound", "", f"On these episodes, {bound_note(bound_check(res))}."]
    return "\n".join(lines) + "\n"


def bound_check(res: dict) -> dict[str, dict]:
    """Per tuner of the new circuit, the episodes (of any seed) on which it beats the planner.

    ``{tuner: {"episodes": k, "of": n, "max_by": m}}``, ``m`` the largest margin over
    the planner's return (negative when it never beats it).
    """
    plan = np.asarray(res[PLANNER]["return"])
    out = {}
    for k, v in res.items():
        if k in PRIVILEGED or k == OTHER_PLANT:
            continue
        by = np.atleast_2d(v["return"]) - plan
        out[k] = {"episodes": int((by > 0).sum()), "of": int(by.size), "max_by": float(by.max())}
    return out


def bound_note(check: dict) -> str:
    """A clause: which tuners beat ``track-planner`` on how many episodes, and by how much."""
    beaten = {k: c for k, c in check.items() if c["episodes"]}
    if not beaten:
        closest = max(c["max_by"] for c in check.values())
        return (
            f"no tuner of the new circuit beats `{PLANNER}` on any episode (the closest "
            f"comes within {-closest:.2f} of it)"
        )
    return ", ".join(
        f"`{k}` beats `{PLANNER}` on {c['episodes']} of {c['of']} episodes (by up to "
        f"{c['max_by']:.2f})"
        for k, c in beaten.items()
    )


def plot_returns(res: dict, path: Path, setting: str) -> None:
    """Left, episode returns per tuner; right, each episode's return minus best-fixed's.

    A box and the episodes, one colour per tuner; a learned tuner's return per episode
    is its seeds' mean, as in its paired tests.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(res)
    colours = colour_map(names)
    ret = {k: np.atleast_2d(res[k]["return"]).mean(axis=0) for k in names}
    others = [k for k in names if k != "best-fixed"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4))
    rng = np.random.default_rng(0)
    panels = (
        (axes[0], names, ret, "episode return (higher: closer tracking)"),
        (
            axes[1],
            others,
            {k: ret[k] - ret["best-fixed"] for k in others},
            "return minus best-fixed's, same episode",
        ),
    )
    for ax, keys, data, label in panels:
        ax.boxplot([data[k] for k in keys], showfliers=False)
        for j, k in enumerate(keys):
            d = data[k]
            ax.plot(1 + j + rng.uniform(-0.15, 0.15, len(d)), d, ".", color=colours[k], alpha=0.6)
        ax.set_xticks(range(1, len(keys) + 1), keys, fontsize=7, rotation=25, ha="right")
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3)
    axes[1].axhline(0.0, color="k", lw=0.8)
    n = len(ret[names[0]])
    fig.suptitle(f"ServoTracking-v0, {setting}: {n} test episodes", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def validation_history(model_path) -> tuple[np.ndarray, np.ndarray] | None:
    """``(steps, validation mean return)`` of a model's run.

    A ``step-student`` run's from its ``train_stats.json`` (each DAgger round's env
    steps so far and validation return), a PPO run's from its TensorBoard events.
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = Path(model_path).parent
    run = run.parent if run.name == "best" else run
    stats = run / "train_stats.json"
    if Path(model_path).suffix == ".npz" and stats.is_file():
        rounds = json.loads(stats.read_text())["rounds"]
        return (
            np.array([r["samples"] for r in rounds]),
            np.array([r["validation_return"] for r in rounds]),
        )
    events = sorted((run / "tb").rglob("events.out.tfevents.*"))
    if not events:
        return None
    acc = EventAccumulator(str(events[-1]), size_guidance={"scalars": 0})
    acc.Reload()
    if "eval/mean_reward" not in acc.Tags()["scalars"]:
        return None
    pts = acc.Scalars("eval/mean_reward")
    return np.array([p.step for p in pts]), np.array([p.value for p in pts])


def plot_validation(spec: str, reference: float, path: Path) -> bool:
    """Each learned run's validation return over training, beside ``best-fixed``'s.

    ``reference``: best-fixed's mean return on the same validation episodes.  False
    (nothing written) if no run of ``spec`` kept its TensorBoard events.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = {}
    for item in filter(None, spec.split(",")):
        name, _, model = item.partition("=")
        hist = validation_history(model)
        if hist is not None:
            curves[name] = hist
    if not curves:
        return False
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for name, (steps, ret) in curves.items():
        ax.plot(steps / 1e6, ret, marker=".", lw=1.2, label=name)
    ax.axhline(reference, color="k", ls="--", lw=1, label="best-fixed")
    ax.set_xlabel("training env steps (millions)")
    ax.set_ylabel("mean return, 16 validation episodes")
    ax.set_title("ServoTracking-v0: validation return while training", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return True


def episode_rows(res: dict) -> list[dict]:
    """``episodes.csv``: one row per tuner, run (a learned tuner's seed) and episode."""
    rows = []
    for k, v in res.items():
        ret, err, err_true = (np.atleast_2d(v[q]) for q in ("return", "error", "error_true"))
        for r in range(ret.shape[0]):
            for i in range(ret.shape[1]):
                rows.append(
                    {
                        "tuner": k,
                        "run": r,
                        "episode": i,
                        "seed": SEED0 + i,
                        "return": float(ret[r, i]),
                        "error": float(err[r, i]),
                        "error_true": float(err_true[r, i]),
                    }
                )
    return rows


def env_options(sensors: str, plant_spread: str) -> dict:
    """The env options of ``--sensors`` and ``--plant-spread`` (``agents.common.settings``)."""
    base = {} if sensors == "ideal" else {"sensors": sensors}
    if plant_spread != "none":
        base["plant_spread"] = plant_spread
    return base


def main(argv=None) -> int:
    """Run every tuner, write the report into ``--out``; 0."""
    ap = argparse.ArgumentParser(prog="python -m agents.benchmark.tracking", description=__doc__)
    ap.add_argument("--out", required=True, help="report directory")
    ap.add_argument("--episodes", type=int, default=48)
    ap.add_argument("--sensors", choices=("ideal", "rig"), default="ideal")
    ap.add_argument(
        "--plant-spread",
        choices=("none", "rig"),
        default="none",
        help="the valves' calibration spread of servo_env.envs.spread (default none)",
    )
    ap.add_argument("--no-figures", action="store_true", help="write the tables and no figure")
    ap.add_argument(
        "--learned",
        default=None,
        help="NAME=PATH,... of ServoTracking PPO models or step-student model.npz files "
        "(NAME.sK pools seeds into NAME); '' for none (default: the shipped seeds of the "
        "registry's learned tuners of the setting)",
    )
    args = ap.parse_args(argv)
    if args.learned is None:
        args.learned = shipped_learned("ideal" if args.plant_spread == "none" else "spread")
    if not 2 <= args.episodes <= 4096:
        ap.error(f"--episodes must be in [2, 4096]; got {args.episodes}")
    for item in filter(None, args.learned.split(",")):
        name, eq, path = item.partition("=")
        if not (name and eq and Path(path).is_file()):
            ap.error(f"--learned: {item!r} is not NAME=PATH of an existing model file")
    out = Path(args.out)
    from agents.common.arguments import writable_dir

    if why := writable_dir(out):
        ap.error(f"--out: {why}")
    out.mkdir(parents=True, exist_ok=True)
    base = env_options(args.sensors, args.plant_spread)
    setting = f"{args.sensors} sensors"
    if args.plant_spread != "none":
        setting += f", the {args.plant_spread} plant spread"
    res = {}
    best, best_val = best_fixed_scored(base)
    table = tuners(1.0, base, best)
    for name, (tuner, kw) in table.items():
        res[name] = run(tuner, args.episodes, {**base, **kw})
        print(f"{name}: mean return {res[name]['return'].mean():.1f}")
    trained = list(learned(args.learned, args.episodes, base).items())
    res.update(trained)
    res[HINDSIGHT] = hindsight(args.episodes, base)
    # the tuners first, then the yardsticks
    res = {k: res[k] for k in sorted(res, key=lambda k: k in PRIVILEGED)}
    stats = aggregate({k: v["return"] for k, v in res.items()})
    against = ("conventional", "best-fixed", "step-model", YARDSTICK)
    pairs = {
        (a, b): paired(res[a]["return"], res[b]["return"])
        for j, b in enumerate(against)
        for a in res
        if a not in PRIVILEGED and a not in against[: j + 1]
    }
    names = [k for k, _ in trained]
    for j, b in enumerate(names):
        pairs.update({(a, b): paired(res[a]["return"], res[b]["return"]) for a in names[j + 1 :]})
    atomic_write_text(out / "episodes.csv", csv_text(episode_rows(res)))
    gap = gap_closed(res)
    atomic_write_text(
        out / "results.csv",
        csv_text([{"tuner": k, **s, "gap_closed": gap[k]} for k, s in stats.items()]),
    )
    atomic_write_text(out / "results.md", markdown(res, stats, pairs, setting, args.episodes))
    atomic_write_text(
        out / "pairs.json", json.dumps({f"{a} vs {b}": p for (a, b), p in pairs.items()}, indent=1)
    )
    atomic_write_text(out / "bound.json", json.dumps(bound_check(res), indent=1))
    if not args.no_figures:
        plot_returns(res, out / "returns.png", setting)
        plot_validation(args.learned, best_val, out / "validation.png")
    print(f"wrote {out}/results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
