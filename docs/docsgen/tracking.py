"""ServoTracking's tables and figures for the templates: the tracking benchmark.

Its per-tuner and paired tables, a paired cell, the bound's check, what the spread
costs each tuner, and the README's table.
"""

from __future__ import annotations

from docsgen.data import Data, GenerateError, copied_table, fmt, md_table


def tracking_table(d: Data, setting="") -> str:
    return copied_table(d.tracking_md[setting]["Per tuner"], align="lrlllrr")


def tracking_pairs_table(d: Data, setting="") -> str:
    return copied_table(d.tracking_md[setting]["Paired comparisons"], align="llllrl")


TRACKING_PAIR_FIELDS = {"diff": 2, "p": 3, "prob": 4, "wins": 5}


def tracking_pair(d: Data, tuner, vs, field, setting=""):
    """A cell of the tracking benchmark's paired table; ``diff`` is its mean difference."""
    cell = d.tpair(tuner, vs, setting)[TRACKING_PAIR_FIELDS[field]]
    return cell.split(" [")[0] if field == "diff" else cell


def _track_planner():
    from agents.baselines import track_planner

    return track_planner


def _setting(setting: str) -> str:
    """A setting's suffix of the snapshot's file names: ``""`` (ideal), ``_rig``, ``_spread``."""
    return "" if setting in ("", "ideal") else f"_{setting.lstrip('_')}"


def tracking_bound(d: Data, setting: str = "") -> str:
    """The tracking report's sentence on its bound, from the snapshot's ``bound.json``."""
    from agents.benchmark.tracking import bound_note

    return bound_note(d.json(f"docs/data/tracking{_setting(setting)}_bound.json"))


def tracking_spread_cost_table(d: Data) -> str:
    """ServoTracking's: each tuner's mean return with the rig's sensors, then with the spread."""
    rows = []
    for r in d.tracking["_spread"]:
        k = r["tuner"]
        row = [f"`{k}`", "", fmt(r["mean"], ".1f"), "", "", fmt(r["gap_closed"], ".2f")]
        try:
            rig = d.trow(k, "_rig")
        except GenerateError:  # a tuner of the spread setting only
            rows.append(row)
            continue
        base = float(rig["mean"])
        row[1], row[3] = fmt(base, ".1f"), format(float(r["mean"]) - base, "+.1f")
        row[4] = fmt(rig["gap_closed"], ".2f")
        rows.append(row)
    head = [
        "tuner",
        "return, rig sensors",
        "with the spread",
        "change",
        "gap closed",
        "with the spread",
    ]
    return md_table(head, rows, "lrrrrr")


# bench/bench_track_bound.py's variants, in its order, as the closed-loop page names them.
TRACK_BOUND_VARIANTS = {
    "beam1": "grid, 1 branch",
    "beam2": "grid, 2 branches",
    "beam4": "grid, 4 branches",
    "beam8": "grid, 8 branches",
    "beam4_refined": "grid, 4 branches, step-by-step refinement (the first version)",
    "beam4_refined_line": "and the open line's beam",
    "shipped": "and the segments scored to the horizon (shipped)",
}


def track_bound_table(d: Data) -> str:
    """``bench/results/track_bound.json``: each planner variant against the snapshot's tuners.

    Per variant: the episodes on which some tuner of the new circuit beats it, the
    largest such margin (negative: the planner's smallest lead), its mean return and
    its seconds for the episodes.
    """
    doc = d.bench("track_bound.json")
    rows = []
    for key, label in TRACK_BOUND_VARIANTS.items():
        v = doc["variants"][key]
        rows.append(
            [
                label,
                fmt(v["episodes_beaten"], ".0f"),
                format(float(v["max_by"]), "+.2f"),
                fmt(v["mean_return"], ".1f"),
                fmt(v["seconds"], ".0f"),
            ]
        )
    head = ["planner", "episodes beaten", "best tuner minus planner, at most", "mean return", "s"]
    return md_table(head, rows, "lrrrr")


def tracking_headline_table(d: Data) -> str:
    """The README's ServoTracking table: mean return, its interval and the gap closed."""
    rows = [
        [
            r["tuner"],
            f"{float(r['mean']):.1f} [{float(r['mean_lo']):.1f}, {float(r['mean_hi']):.1f}]",
            f"{float(r['gap_closed']):.2f}",
        ]
        for r in d.tracking[""]
    ]
    return md_table(["tuner", "episode return, mean [95 % CI]", "gap closed"], rows, "lrr")


def tracking_target_win(d: Data, setting: str, tuner: str, vs: str = "step-model") -> str:
    """Whether ``tuner`` beats ``vs`` by the issue's test (mean ahead, Wilcoxon p < 0.05)."""
    r = d.tpair(tuner, vs, _setting(setting))
    diff = float(r[TRACKING_PAIR_FIELDS["diff"]].split(" [")[0])
    p = r[TRACKING_PAIR_FIELDS["p"]]
    return f"is {'met' if diff > 0 and float(p) < 0.05 else 'missed'} (p {p})"


def tracking_target_gap(d: Data, setting: str, tuner: str, target: str) -> str:
    """``met (G)`` or ``missed by T - G (G)``, for ``tuner``'s gap closed ``G``."""
    g, t = float(d.trow(tuner, _setting(setting))["gap_closed"]), float(target)
    return f"met ({g:.2f})" if g >= t else f"missed by {t - g:.2f} ({g:.2f})"
