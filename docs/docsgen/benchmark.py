"""ServoTuning's tables and figures for the templates: the benchmark's three settings.

The summaries, the headline by track, the paired comparisons, the gap to the planner,
the `x0` limits, the identification notes, the sensitivity and ablation tables, what the
plant spread costs, and the retired tuners.
"""

from __future__ import annotations

import json
import re

from agents.benchmark.markdown import find_row
from docsgen.data import (
    DATA,
    HEADS,
    METRICS,
    PAIRED_FIELDS,
    PLANNER,
    REFERENCE,
    Data,
    GenerateError,
    copied_table,
    fmt,
    md_table,
    pm,
    policy_name,
    read_csv,
)

IDENT = re.compile(
    r"^(?P<policy>\S+) condition identification, mean \|error\| over all "
    r"steps: (?P<rest>.*)$"
)


X0_LIMIT = re.compile(
    r"^(?P<label>\S+): x0 at its upper limit \((?P<limit>[\d.]+)\) on "
    r"(?P<pct>[\d.]+) % of steps$"
)


def summary_table(d: Data, group="all", setting="") -> str:
    """One group's rows of ``results.csv`` (the number of episodes is the section's title's,
    the runs are the tuners table's)."""
    rows = [
        [policy_name(r["policy"]), *(pm(r, m) for m in METRICS)]
        for r in d.summary[setting]
        if r["group"] == group
    ]
    if not rows:
        raise GenerateError(f"no summary rows for group {group!r}")
    return md_table(["policy", *HEADS], rows, "l" + "r" * len(HEADS))


def oracle_fraction(d: Data, policy, group, metric="time", setting=""):
    rows = d.section("Against the oracle", setting)
    col = 2 if metric == "time" else 3
    for r in rows[1:]:
        if r[0] == policy and r[1] == group:
            return r[col].split(" (")[0]
    raise GenerateError(f"no oracle row {policy!r} / {group!r}")


def _headline_figures(d: Data, setting: str) -> dict[str, list[str]]:
    """Per tuner of ``setting``: its mean episode reward, time in zone and gap closed."""
    out = {}
    for r in d.summary[setting]:
        if r["group"] != "all":
            continue
        p = r["policy"]
        bound = {REFERENCE: "", PLANNER: "1 (bound)"}
        gap = bound[p] if p in bound else gap_value(d, p, "all", "gap", setting)
        if p not in bound and gap_value(d, p, "all", "best", setting):
            gap = f"**{gap}**"  # the best of its track
        out[p] = [pm(r, "episode_reward", 1), fmt(r["time_in_zone_pct"], ".1f"), gap]
    return out


def by_track(tuners) -> list[str]:
    """``tuners`` ordered by what they use (``registry.USES``), stable within a track."""
    from agents.common import registry

    return sorted(tuners, key=lambda p: registry.USES.index(registry.spec(p).uses))


def _uses_runs(p: str) -> list:
    from agents.common import registry

    spec = registry.spec(p)
    return [spec.uses, len(spec.runs) if spec.learned else 1]


def setting_headline_table(d: Data, setting: str = "ideal") -> str:
    """The site's home table of one setting: narrow enough for the page at 1280 px."""
    figs = _headline_figures(d, "" if setting == "ideal" else setting)
    rows = [[policy_name(p), *_uses_runs(p), *figs[p]] for p in by_track(figs)]
    head = ["tuner", "uses", "runs", "episode reward", "in zone %", "gap closed"]
    return md_table(head, rows, "llrrrr")


def headline_table(d: Data) -> str:
    """The README's lean table: each tuner, what it uses, both settings' headline figures.

    By track (what a tuner uses), the best gap closed of each track in bold.  A tuner
    benchmarked in one setting only has blanks in the other's columns.
    """
    ideal, real = _headline_figures(d, ""), _headline_figures(d, "realistic")
    rows = [
        [policy_name(p), *_uses_runs(p), *ideal.get(p, [""] * 3), *real.get(p, [""] * 3)]
        for p in by_track(dict.fromkeys([*ideal, *real]))
    ]
    return md_table(
        [
            "tuner",
            "uses",
            "runs",
            "ideal: reward",
            "in zone %",
            "gap closed",
            "realistic: reward",
            "in zone %",
            "gap closed",
        ],
        rows,
        "llrrrrrrr",
    )


def paired_table(d: Data, group="all", setting="") -> str:
    rows = d.section("Paired comparisons", setting)
    return copied_table(rows, lambda r: r[2] == group, "llllrrrr")


def aggregate_table(d: Data, group="all", setting="") -> str:
    rows = d.section("Aggregates", setting)
    return copied_table(rows, lambda r: r[1] == group, "llrrrr")


def oracle_table(d: Data, setting="") -> str:
    rows = d.section("Against the oracle", setting)
    return copied_table(rows, None, "llrr")


def gap_table(d: Data, group="all", setting="") -> str:
    """One group's rows of results.md's gap table, by track (each track's best in bold)."""
    rows = d.section("Against the planner", setting)
    g = rows[0].index("group")  # by header: a snapshot of the history has no uses column
    return copied_table(rows, lambda r: r[g] == group, "l" * (len(rows[0]) - 2) + "rr")


def gap_value(d: Data, policy, group, field="gap", setting="") -> str:
    """A policy's gap closed (``gap``: the point, ``interval``: point and interval), its
    episodes above the planner (``above``) or whether it is its track's best (``best``:
    ``"yes"`` or ``""``), from results.md."""
    row = find_row(d.section("Against the planner", setting), policy=policy, group=group)
    if row is None:
        raise GenerateError(f"no gap row {policy!r} / {group!r} ({setting or 'default'})")
    raw = row["gap closed"]
    cell = raw.replace("**", "")
    if field == "above":
        return row["episodes above the planner"]
    if field == "best":
        return "yes" if raw.startswith("**") else ""
    return cell if field == "interval" else cell.split(" [")[0]


def x0_limits(d: Data, setting="") -> dict[str, float]:
    out = {}
    for line in d.notes(setting):
        m = X0_LIMIT.match(line)
        if m:
            out[m["label"]] = float(m["pct"])
    return out


def x0_limit(d: Data, prefix, setting="") -> str:
    """The share of steps at ``x0``'s upper limit: one label's, or the range over a
    policy's seeds (``ppo`` matches ``ppo`` and ``ppo.sN``)."""
    lim = x0_limits(d, setting)
    vals = [v for k, v in lim.items() if k == prefix or k.startswith(prefix + ".s")]
    if not vals:
        raise GenerateError(f"no x0-limit note for {prefix!r}")
    lo, hi = min(vals), max(vals)
    return f"{lo:.1f} %" if lo == hi else f"{lo:.1f}-{hi:.1f} %"


def x0_limit_table(d: Data, setting="") -> str:
    lim = x0_limits(d, setting)
    bases = list(dict.fromkeys(k.split(".s")[0] for k in lim))
    rows = [[b, x0_limit(d, b, setting)] for b in bases]
    return md_table(["policy", "steps at x0's upper limit (range over seeds)"], rows, "lr")


def ident(d: Data, policy, key, setting="") -> str:
    for line in d.notes(setting):
        m = IDENT.match(line)
        if m and m["policy"] == policy:
            for part in m["rest"].split(", "):
                name, _, value = part.partition(" ")
                if name == key:
                    return value.split(" ")[0]
    raise GenerateError(f"no identification note {policy!r} / {key!r}")


def paired_value(d: Data, policy, vs, group, metric, field, setting="") -> str:
    rows = d.section("Paired comparisons", setting)
    for r in rows[1:]:
        if r[:4] == [policy, vs, group, metric]:
            if field in PAIRED_FIELDS:
                nums = re.findall(r"[+-]?[\d.]+(?:e[+-]?\d+)?", r[4])
                return nums[PAIRED_FIELDS[field]]
            if field == "interval":
                return r[4]
            if field == "p":
                return r[5]
            if field == "pbetter":
                return r[6]
            won, tied, lost = (x.strip() for x in r[7].split("/"))
            return {"won": won, "tied": tied, "lost": lost}[field]
    raise GenerateError(f"no paired row {policy} vs {vs} / {group} / {metric}")


def _sensitivity(d: Data) -> dict:
    return json.loads((d._data / "sensitivity.json").read_text(encoding="utf-8"))


def sensitivity_table(d: Data) -> str:
    """``servo_env.cli.sensitivity``'s rows: each parameter at ``1 - d`` and ``1 + d``,
    the largest mean regret first."""
    doc = _sensitivity(d)
    rows = sorted(doc["rows"], key=lambda r: -max(
        q["regret_mean_db"] for q in doc["rows"] if q["parameter"] == r["parameter"]))  # fmt: skip
    body = [
        [f"`{r['parameter']}`", f"{r['d']:+.0%}", f"{r['shift_mean_db']:.3f}",
         f"{r['shift_max_db']:.3f}", f"{r['regret_mean_db']:.3f}", f"{r['regret_max_db']:.3f}"]
        for r in rows
    ]  # fmt: skip
    head = ["parameter", "change", "shift, mean dB", "max", "regret, mean dB", "max"]
    return md_table(head, body, "lrrrrr")


def ablation_table(d: Data, k) -> str:
    rows = d.ablation_tables[int(k)]
    text = copied_table(rows)
    if int(k) == 0 and d.ablation_footnote:
        text += "\n\n" + "\n".join(d.ablation_footnote)
    return text


def datasets_table(d: Data) -> str:
    """The Minari datasets of the full build (``docs/data/datasets.json``).

    Ids are shown under their namespace ``servo_env/ServoTuning/``.
    """
    ns = "servo_env/ServoTuning/"
    rows = [
        [
            f"`{r['id'].removeprefix(ns)}`",
            f"`{r['policy'].split('=')[0]}`",
            str(r["episodes"]),
            fmt(r["seconds"], ".0f"),
            fmt(r["mean_return"], ".2f"),
            fmt(r["time_in_zone_pct"], ".1f"),
        ]
        for r in d.json("docs/data/datasets.json").values()
    ]
    head = ["id (in servo_env/ServoTuning/)", "tuner", "episodes", "build s", "mean return"]
    return md_table([*head, "in zone %"], rows, "llrrrr")


def wilcoxon_exact(d: Data, setting: str, policy: str, vs: str, metric: str = "episode_reward"):
    """The paired Wilcoxon p of ``policy`` against ``vs``, to 4 places, from the episodes.

    ``results.md`` prints p to two significant digits, which cannot tell 0.0501 from a
    target of 0.05: this recomputes it (``agents.benchmark.stats.paired``, as
    ``evaluate.py`` does) from the snapshot's ``SETTING_episodes.csv``, per episode the
    mean over a learned tuner's seeds.
    """
    import numpy as np

    from agents.benchmark.stats import paired  # scipy, for this one figure

    name = "episodes.csv" if setting == "ideal" else f"{setting}_episodes.csv"
    rows = sorted(read_csv(d._data / name), key=lambda r: int(r["episode"]))

    def runs(p):
        mine = [r for r in rows if r["policy"] == p]
        if not mine:
            raise GenerateError(f"{name} has no episodes of {p}")
        labels = sorted({r["run"] for r in mine})
        return np.array([[float(r[metric]) for r in mine if r["run"] == lab] for lab in labels])

    return f"{paired(runs(policy), runs(vs))['p_wilcoxon']:.4f}"


def spread_cost_table(d: Data) -> str:
    """What the plant spread costs each tuner of both: realistic, then realistic plus spread.

    Mean episode reward and gap closed to the planner in each setting (the same 48
    episodes and seeds), and the reward lost.
    """

    def gap(p, setting):
        return "1 (bound)" if p == PLANNER else gap_value(d, p, "all", "gap", setting)

    rows = []
    for r in d.summary["spread"]:
        p = r["policy"]
        if r["group"] != "all" or p == REFERENCE:
            continue
        row = [policy_name(p), "", fmt(r["episode_reward"], ".2f"), "", "", gap(p, "spread")]
        try:
            real = d.row(p, "all", "realistic")
        except GenerateError:  # a tuner of the spread setting only
            rows.append(row)
            continue
        change = float(r["episode_reward"]) - float(real["episode_reward"])
        row[1], row[3] = fmt(real["episode_reward"], ".2f"), format(change, "+.2f")
        row[4] = gap(p, "realistic")
        rows.append(row)
    head = [
        "tuner",
        "reward, realistic",
        "with the spread",
        "change",
        "gap closed",
        "with the spread",
    ]
    return md_table(head, rows, "lrrrrr")


def retired_table(d: Data) -> str:
    """One row per retired tuner: what superseded it and its last figures (all episodes)."""
    doc = json.loads((DATA / "history" / "retired.json").read_text(encoding="utf-8"))
    rows = []
    for t in doc["tuners"]:
        setting = "realistic" if t["setting"] == "realistic" else ""
        if t["env"] == "tracking":
            r = d.history.trow(t["name"], "" if t["setting"] == "ideal" else "_rig")
            last = f"return {fmt(r['mean'], '.1f')}, gap closed {fmt(r['gap_closed'], '.2f')}"
        else:
            r = d.history.row(t["name"], "all", setting)
            last = (
                f"reward {pm(r, 'episode_reward', 1)}, "
                f"{fmt(r['time_in_zone_pct'], '.1f')} % in zone, "
                f"gap closed {gap_value(d.history, t['name'], 'all', 'gap', setting)}"
            )
        rows.append([f"`{t['name']}`", t["setting"], t["superseded_by"], last])
    head = ["tuner", "setting", "retired for", f"last figures (at {doc['commit']})"]
    return md_table(head, rows)
