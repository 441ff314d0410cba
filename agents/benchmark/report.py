"""The benchmark's tables, from per-episode metrics of every policy (figures: ``figures.py``).

Input: ``metrics[label]``, per-episode metric arrays ``(episodes,)`` of each policy
row of ``evaluate.py``, all on the same episodes, and each episode's group (from the
scenario file's ``meta.groups``, whatever they are called).  Labels ``NAME.sN`` are
training seed ``N`` of policy ``NAME``: they are pooled into one policy with a
``(runs, episodes)`` array per metric.

Tables (``results.md``, ``results.csv``, ``episodes.csv``):

* per policy and group: mean and 95 % Student-t interval over episodes (of the run
  mean, for a pooled policy) -- the descriptive table;
* per policy and group: IQM and mean of time in zone and zone margin with 95 %
  stratified-bootstrap intervals over runs and episodes (``benchmark_stats.aggregate``);
* paired comparisons on the same episodes against ``zone-table``, ``zone-adaptive``,
  ``zone-mpc``, ``zone-oracle`` and ``zone-oracle-mpc`` (those in the run), of episode
  reward, time in zone and margin
  (``benchmark_stats.paired``: mean difference and its interval, Wilcoxon signed-rank
  p-value, probability of improvement);
* each policy's fraction of the oracle's time in zone and margin per group, against
  the targets 95 % and 85 %;
* with ``zone-planner`` and ``zone-table`` in the run, each policy's **gap closed**
  between them on episode reward (``gap.csv``, :func:`gap_rows`) and the episodes on
  which it beat the planner (violations of the bound);
* ``episodes.csv``: one row per policy, run and episode.

``conventional`` is the reference circuit: its 100 % in zone and 0 dB margins hold
by the zone's definition, so it is listed apart, never compared.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np
from scipy import stats

from agents.benchmark.stats import REPS, aggregate, paired
from agents.benchmark.stats import SEED as STATS_SEED
from agents.common.metrics import HEADS, KEY_METRICS, METRICS, PAIRED_METRICS, TARGETS, ci95
from agents.common.registry import BASELINES, USES
from servo_env.common.fileio import atomic_write_text

REFERENCE = "conventional"
PLANNER = "zone-planner"  # the clairvoyant bound the gap closed is measured to
FLOOR = "zone-table"  # the thesis's method: where the gap closed counts from
# An episode reward above the planner's by more than this is a violation of the bound
# (the env's rewards are float32, a 200-step sum carries ~1e-5 of rounding).
VIOLATION_TOL = 1e-4
# Paired comparisons: each learned policy against every reference; among the baselines,
# the on-line computer against the table, its refinements against it, and the causal
# tuners against the oracles.
REFS = (
    "zone-table",
    "zone-adaptive",
    "zone-mpc",
    "zone-mpc-valves",
    "zone-oracle",
    "zone-oracle-mpc",
)
BASELINE_PAIRS = {
    "zone-table": ("zone-adaptive",),
    "zone-adaptive": ("zone-mpc",),
    "zone-mpc": ("zone-mpc-valves",),
    "zone-mpc-valves": (),
    "zone-oracle": ("zone-table", "zone-adaptive", "zone-mpc", "zone-oracle-mpc", PLANNER),
    "zone-oracle-mpc": ("zone-mpc", PLANNER),
}
SEED = re.compile(r"^(?P<base>.+)\.s(?P<seed>\d+)$")


def base_name(label: str) -> str:
    """The policy a row label pools into: ``NAME`` for a seed ``NAME.sN``, else the label."""
    m = SEED.match(label)
    return m["base"] if m else label


def pool(metrics: dict) -> tuple[dict, dict]:
    """``{policy: {metric: (runs, episodes)}}`` and ``{policy: [labels]}``, seeds pooled."""
    members: dict = {}
    for label in metrics:
        members.setdefault(base_name(label), []).append(label)
    pooled = {
        base: {k: np.stack([np.asarray(metrics[lb][k], float) for lb in labels]) for k in METRICS}
        for base, labels in members.items()
    }
    return pooled, members


def group_names(groups) -> list[str]:
    """The scenario file's groups in order of appearance, then ``all`` (if more than one)."""
    names = list(dict.fromkeys(groups))
    return [*names, "all"] if len(names) > 1 else names


def group_mask(groups, group):
    """The episodes of ``group`` (``"all"``: every episode), as a boolean mask."""
    g = np.asarray(groups)
    return np.ones(len(g), bool) if group == "all" else g == group


def summary_rows(pooled: dict, groups) -> list[dict]:
    """Per policy and group: each metric's mean and 95 % Student-t half-width.

    Over episodes (of the run mean, for a pooled policy), rounded to 4 places; with the
    numbers of runs and episodes.
    """
    rows = []
    for name, m in pooled.items():
        for group in group_names(groups):
            sel = group_mask(groups, group)
            row = {
                "policy": name,
                "group": group,
                "runs": m[METRICS[0]].shape[0],
                "episodes": int(sel.sum()),
            }
            for k in METRICS:
                mean, half = ci95(m[k][:, sel].mean(axis=0))
                row[k], row[f"{k}_ci95"] = round(mean, 4), round(half, 4)
            rows.append(row)
    return rows


def aggregate_rows(pooled: dict, groups) -> list[dict]:
    """Per policy (not the reference), group and key metric: ``aggregate``'s IQM and mean.

    With their 95 % intervals over runs and episodes, rounded to 4 places.
    """
    rows = []
    for group in group_names(groups):
        sel = group_mask(groups, group)
        for k in KEY_METRICS:
            agg = aggregate({n: m[k][:, sel] for n, m in pooled.items() if n != REFERENCE})
            for n, a in agg.items():
                rows.append(
                    {
                        "policy": n,
                        "group": group,
                        "metric": k,
                        **{f: round(v, 4) for f, v in a.items()},
                    }
                )
    return rows


def paired_rows(pooled: dict, groups, refs=REFS) -> list[dict]:
    """Per policy, reference of ``refs``, group and key metric: ``paired`` against it.

    On the same episodes; a baseline only against its ``BASELINE_PAIRS``.  Floats are
    rounded to 6 places, ``p_wilcoxon`` left whole.
    """
    rows = []
    for group in group_names(groups):
        sel = group_mask(groups, group)
        for ref in refs:
            if ref not in pooled:
                continue
            for n, m in pooled.items():
                if n == ref or (n in BASELINES and n not in BASELINE_PAIRS[ref]):
                    continue
                for k in PAIRED_METRICS:
                    r = paired(m[k][:, sel], pooled[ref][k][:, sel])
                    rows.append(
                        {
                            "policy": n,
                            "vs": ref,
                            "group": group,
                            "metric": k,
                            **{
                                f: (
                                    round(v, 6) if isinstance(v, float) and f != "p_wilcoxon" else v
                                )
                                for f, v in r.items()
                            },
                        }
                    )
    return rows


def oracle_rows(pooled: dict, groups, oracle: str = "zone-oracle") -> list[dict]:
    """Each policy's fraction of the oracle's mean time in zone and margin, per group."""
    if oracle not in pooled:
        return []
    rows = []
    for group in group_names(groups):
        sel = group_mask(groups, group)
        ref = {k: pooled[oracle][k][:, sel].mean() for k in KEY_METRICS}
        for n, m in pooled.items():
            if n in (REFERENCE, oracle):
                continue
            row = {"policy": n, "group": group}
            for k in KEY_METRICS:
                # A fraction of a margin that is not positive means nothing: left out.
                frac = float(m[k][:, sel].mean() / ref[k]) if ref[k] > 0 else None
                row[f"{k}_of_oracle"] = None if frac is None else round(frac, 4)
                row[f"{k}_target_met"] = None if frac is None else bool(frac >= TARGETS[k])
            rows.append(row)
    return rows


def gap_closed(r, floor, bound) -> float:
    """``(mean R - mean R_floor) / (mean R_bound - mean R_floor)`` of per-episode arrays."""
    return float((np.mean(r) - np.mean(floor)) / (np.mean(bound) - np.mean(floor)))


def gap_rows(pooled: dict, groups, reps: int = REPS, tracks: dict | None = None) -> list[dict]:
    """Per policy and group: the gap closed from ``zone-table`` to ``zone-planner``.

    ``tracks``: each policy's track, what it uses when it runs (``registry.USES``;
    default ``observations``); within each group the rows go by track, in
    ``registry.USES``'s order, and ``best_in_track`` marks each track's largest gap closed.

    On the episode reward (:func:`gap_closed`, run means per episode), with a 95 %
    paired percentile bootstrap over the episodes (``scipy.stats.bootstrap``, the
    three arrays resampled together), and the episodes on which the policy earned
    more than the planner (``violations``: a bound that is beaten is a bug).
    """
    if PLANNER not in pooled or FLOOR not in pooled:
        return []
    rows: list[dict] = []
    key = METRICS[0]
    tracks = tracks or {}
    for group in group_names(groups):
        first = len(rows)
        sel = group_mask(groups, group)
        lo = pooled[FLOOR][key][:, sel].mean(axis=0)
        hi = pooled[PLANNER][key][:, sel].mean(axis=0)
        for n, m in pooled.items():
            if n in (REFERENCE, PLANNER):
                continue
            r = m[key][:, sel].mean(axis=0)
            if len(r) > 1 and n != FLOOR:
                ci = stats.bootstrap(
                    (r, lo, hi),
                    gap_closed,
                    paired=True,
                    vectorized=False,
                    n_resamples=reps,
                    confidence_level=0.95,
                    random_state=np.random.default_rng(STATS_SEED),
                    method="percentile",
                ).confidence_interval
                g_lo, g_hi = float(ci.low), float(ci.high)
            else:
                g_lo = g_hi = gap_closed(r, lo, hi)
            beats = m[key][:, sel] > pooled[PLANNER][key][:, sel].mean(axis=0) + VIOLATION_TOL
            rows.append(
                {
                    "policy": n,
                    "uses": tracks.get(n, USES[0]),
                    "group": group,
                    "gap_closed": round(gap_closed(r, lo, hi), 4),
                    "gap_closed_lo": round(g_lo, 4),
                    "gap_closed_hi": round(g_hi, 4),
                    "violations": int(beats.any(axis=0).sum()),
                }
            )
        rows[first:] = sorted(rows[first:], key=lambda r: USES.index(r["uses"]))
        for r in rows[first:]:
            mine = [q["gap_closed"] for q in rows[first:] if q["uses"] == r["uses"]]
            r["best_in_track"] = r["gap_closed"] == max(mine)
    return rows


def csv_text(rows: list[dict]) -> str:
    """``rows`` (dicts with the same keys) as CSV text with a header."""
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def episode_rows(metrics: dict, groups, episodes=None) -> list[dict]:
    """One row per label and episode: policy, run, group and every metric.

    The policy pools seeds (``NAME.sN`` is run ``N`` of ``NAME``, else run 0); metrics
    are rounded to 6 places.  ``episodes``: the episodes' indices in their set (default
    ``0 .. n-1``; a sample's own, ``evaluate.py --episodes``).
    """
    index = range(len(groups)) if episodes is None else [int(e) for e in episodes]
    rows = []
    for label, m in metrics.items():
        s = SEED.match(label)
        for e in range(len(groups)):
            rows.append(
                {
                    "policy": s["base"] if s else label,
                    "run": int(s["seed"]) if s else 0,
                    "label": label,
                    "episode": index[e],
                    "group": groups[e],
                    **{k: round(float(m[k][e]), 6) for k in METRICS},
                }
            )
    return rows


DEFINITIONS = (
    "Metrics, per episode, then averaged over episodes: **episode reward** is the sum of "
    "the env's rewards; **time in zone %** the share of steps whose zone margin is >= 0; "
    "**zone margin dB** the mean of `min(G - G_c, P_c - P)`; **gain adv. dB** the mean "
    "of `G - G_c`, the applied tuning's steady-state gain over the conventional "
    "circuit's at the same condition; **peak margin dB** the mean of `P_c - P`, the "
    "conventional circuit's resonance peak over the tuning's; **worst peak excess dB** "
    "the episode's largest `max(0, P - P_c)`; **travel** the episode's sum of set-point "
    "moves `(|du_x0| + |du_p_r|) / 2`, in action units (each set-point spans [-1, 1]).  "
    "`G`, `P`, `G_c`, `P_c` are the atlas's, at the true condition."
)


def write(
    out: Path,
    metrics: dict,
    groups,
    notes: list[str],
    context: list[str] | None = None,
    episodes=None,
    tracks: dict | None = None,
) -> dict:
    """Write ``results.md``, ``results.csv`` and ``episodes.csv``; returns the tables.

    ``context``: lines under the title naming what was run (scenario set, atlas);
    ``episodes``: the episodes' indices in their set (:func:`episode_rows`);
    ``tracks``: each policy's track (:func:`gap_rows`).
    """
    pooled, members = pool(metrics)
    tables = {
        "summary": summary_rows(pooled, groups),
        "aggregate": aggregate_rows(pooled, groups),
        "paired": paired_rows(pooled, groups),
        "oracle": oracle_rows(pooled, groups),
        "gap": gap_rows(pooled, groups, tracks=tracks),
    }
    atomic_write_text(out / "results.csv", csv_text(tables["summary"]))
    atomic_write_text(out / "episodes.csv", csv_text(episode_rows(metrics, groups, episodes)))
    if tables["gap"]:
        atomic_write_text(out / "gap.csv", csv_text(tables["gap"]))
    lines = [
        "# servo_env/ServoTuning-v1 benchmark",
        "",
        *[x for line in context or [] for x in (line, "")],
        DEFINITIONS,
        "",
        "Per policy and group: mean +- 95 % CI over episodes (of the run mean where a "
        "policy has several training runs).  `conventional` is the reference circuit: "
        "its 100 % and 0 dB hold by the zone's definition (not a result).",
        "",
        "| policy | group | runs | n | " + " | ".join(HEADS.values()) + " |",
        "|" + "---|" * (4 + len(HEADS)),
    ]
    for r in tables["summary"]:
        name = r["policy"] + (" (reference)" if r["policy"] == REFERENCE else "")
        cells = [name, r["group"], str(r["runs"]), str(r["episodes"])]
        cells += [f"{r[k]:.2f} +- {r[k + '_ci95']:.2f}" for k in METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Aggregates over runs and episodes",
        "",
        "Interquartile mean (IQM) and mean with 95 % stratified-bootstrap intervals "
        "(episodes resampled, then runs within each; agents/benchmark/stats.py).",
        "",
        "| policy | group | time in zone % IQM | mean | zone margin dB IQM | mean |",
        "|---|---|---|---|---|---|",
    ]
    agg = {(r["policy"], r["group"], r["metric"]): r for r in tables["aggregate"]}
    for (pol, group, metric), r in agg.items():
        if metric != KEY_METRICS[0]:
            continue
        s = agg[(pol, group, KEY_METRICS[1])]
        lines.append(
            f"| {pol} | {group} | {r['iqm']:.2f} [{r['iqm_lo']:.2f}, {r['iqm_hi']:.2f}]"
            f" | {r['mean']:.2f} [{r['mean_lo']:.2f}, {r['mean_hi']:.2f}] | "
            f"{s['iqm']:.3f} [{s['iqm_lo']:.3f}, {s['iqm_hi']:.3f}] | "
            f"{s['mean']:.3f} [{s['mean_lo']:.3f}, {s['mean_hi']:.3f}] |"
        )
    if tables["paired"]:
        lines += [
            "",
            "## Paired comparisons on the same episodes",
            "",
            "Mean per-episode difference (policy - reference) with a 95 % paired "
            "bootstrap interval; two-sided Wilcoxon signed-rank test; probability of "
            "improvement P(policy > reference); episodes won / tied / lost.",
            "",
            "| policy | vs | group | metric | difference | Wilcoxon p | P(better) | "
            "won / tied / lost |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in tables["paired"]:
            lines.append(
                f"| {r['policy']} | {r['vs']} | {r['group']} | {r['metric']} | "
                f"{r['diff']:+.3f} [{r['diff_lo']:+.3f}, {r['diff_hi']:+.3f}] | "
                f"{r['p_wilcoxon']:.2g} | {r['prob_improvement']:.2f} | "
                f"{r['wins']} / {r['ties']} / {r['losses']} |"
            )
    if tables["oracle"]:
        lines += [
            "",
            "## Against the oracle",
            "",
            "Mean over runs and episodes as a fraction of the oracle's; targets: time "
            "in zone >= 95 %, margin >= 85 %.",
            "",
            "| policy | group | time in zone / oracle | margin / oracle |",
            "|---|---|---|---|",
        ]

        def cell(r, k):
            f = r[f"{k}_of_oracle"]
            if f is None:
                return "n/a (the oracle's is <= 0)"
            return f"{100 * f:.1f} % {'(met)' if r[f'{k}_target_met'] else '(missed)'}"

        for r in tables["oracle"]:
            if r["policy"] == "fixed":
                continue  # a fraction of the oracle for a tuning that never adapts: noise
            lines.append(
                f"| {r['policy']} | {r['group']} | {cell(r, KEY_METRICS[0])} | "
                f"{cell(r, KEY_METRICS[1])} |"
            )
    if tables["gap"]:
        lines += [
            "",
            "## Against the planner",
            "",
            f"**gap closed**: `(R - R_{FLOOR}) / (R_{PLANNER} - R_{FLOOR})` of the mean "
            f"episode rewards, 0 at the thesis's table and 1 at the clairvoyant planner "
            "(it knows the episode's conditions, the rate limits and the sag, and plans "
            "the path of best reward); 95 % paired bootstrap interval over episodes.  "
            "**episodes above the planner**: where a policy earned more than the bound "
            f"(by more than {VIOLATION_TOL:g}), each a violation to explain.  By track, "
            "what a tuner uses when it runs (each including the ones before): the "
            "observations; the model (atlas, identification); the true condition; the "
            "future.  The largest gap closed of each track and group in bold.",
            "",
            "| policy | uses | group | gap closed | episodes above the planner |",
            "|---|---|---|---|---|",
        ]
        for r in tables["gap"]:
            g = f"{r['gap_closed']:.3f}"
            lines.append(
                f"| {r['policy']} | {r['uses']} | {r['group']} | "
                + (f"**{g}**" if r["best_in_track"] else g)
                + f" [{r['gap_closed_lo']:.3f}, {r['gap_closed_hi']:.3f}] | {r['violations']} |"
            )
    runs = {b: labels for b, labels in members.items() if len(labels) > 1}
    if runs:
        lines += ["", "Pooled runs: " + "; ".join(f"{b}: {', '.join(v)}" for b, v in runs.items())]
    lines += ["", *notes, ""]
    atomic_write_text(out / "results.md", "\n".join(lines))
    return tables
