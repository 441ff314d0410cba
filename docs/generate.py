"""Generate the docs' data pages and the README's benchmark table from measured data.

    .venv/bin/python docs/generate.py           # snapshot report/ (if there), write the pages
    .venv/bin/python docs/generate.py --check   # exit 1 if a generated file is out of date
    .venv/bin/python docs/generate.py --no-snapshot   # the pages from docs/data/ as it is

Inputs:

* ``report/`` (written by ``make run``).  When ``report/results.csv`` exists, the tables'
  data are first copied into the committed snapshot ``docs/data/``
  (``results.csv``, ``results.md``, ``episodes.csv`` and their ``realistic_`` twins,
  ``ablation.md``; the line of ``results.md`` that times each policy is left out, as it
  changes from run to run) and the figures into ``docs/figures/``.  Without ``report/``
  (CI runs ``make test``, not ``make run``) the snapshot is used as it is.
* ``bench/results/*.json`` (written by ``make bench``).
* ``agents/data/ppo/s1/train_stats.json`` (written by the training run).

Outputs: every ``docs/templates/NAME.md`` rendered into ``docs/NAME.md``, and the table
between ``<!-- benchmark:start -->`` and ``<!-- benchmark:end -->`` in ``README.md``.
A template holds ``{{ name arg ... }}`` placeholders, each replaced by a figure or a
table from the data above (see ``Data`` and ``FUNCTIONS``); nothing else is changed.
``tests/test_docs.py`` fails when a generated file differs from what this script makes.
"""

from __future__ import annotations

import argparse
import csv
import difflib
import json
import math
import re
import shutil
import statistics
import sys
from pathlib import Path

from agents.benchmark.markdown import find_row, md_tables
from agents.common import metrics
from servo_env import ENV_ID, TRACKING_ID

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
DATA = DOCS / "data"
FIGURES = DOCS / "figures"
TEMPLATES = DOCS / "templates"
REPORT = ROOT / "report"
BENCH = ROOT / "bench" / "results"
README = ROOT / "README.md"
START, END = "<!-- benchmark:start -->", "<!-- benchmark:end -->"
TRACKING_START, TRACKING_END = "<!-- tracking:start -->", "<!-- tracking:end -->"
PATHS_START, PATHS_END = "<!-- paths:start -->", "<!-- paths:end -->"

# report/ file -> snapshot file name
SNAPSHOT = {
    "results.csv": "results.csv",
    "results.md": "results.md",
    "episodes.csv": "episodes.csv",
    "realistic/results.csv": "realistic_results.csv",
    "realistic/episodes.csv": "realistic_episodes.csv",
    "realistic/results.md": "realistic_results.md",
    "spread/results.csv": "spread_results.csv",
    "spread/episodes.csv": "spread_episodes.csv",
    "spread/results.md": "spread_results.md",
    "ablation.md": "ablation.md",
    "sensitivity.json": "sensitivity.json",
    "tracking/results.csv": "tracking_results.csv",
    "tracking/episodes.csv": "tracking_episodes.csv",
    "tracking/results.md": "tracking_results.md",
    "tracking/rig/results.csv": "tracking_rig_results.csv",
    "tracking/rig/episodes.csv": "tracking_rig_episodes.csv",
    "tracking/rig/results.md": "tracking_rig_results.md",
    "tracking/spread/results.csv": "tracking_spread_results.csv",
    "tracking/spread/episodes.csv": "tracking_spread_episodes.csv",
    "tracking/spread/results.md": "tracking_spread_results.md",
    "tracking/bound.json": "tracking_bound.json",
    "tracking/rig/bound.json": "tracking_rig_bound.json",
    "tracking/spread/bound.json": "tracking_spread_bound.json",
}
# report/ figure -> docs/figures/ name, for the figures below report/'s top level
NESTED_FIGURES = {
    "tracking/returns.png": "tracking_returns.png",
    "tracking/rig/returns.png": "tracking_rig_returns.png",
    "tracking/validation.png": "tracking_validation.png",
    "closed_loop/step.png": "step.png",
    "closed_loop/settling_map.png": "settling_map.png",
}
FIGURE_FILES = (
    "zone.png",
    "bode.png",
    "bode_floor.png",
    "episodes.png",
    "traces.png",
    "tunings.png",
    "sensitivity.png",
)
VOLATILE = re.compile(r"^seconds per policy: ")  # wall times of the run, not results

METRICS = metrics.METRICS
HEADS = tuple(metrics.HEADS.values())
REFERENCE = "conventional"
PLANNER = "zone-planner"
GROUP_TITLES = {
    "all": "all episodes",
    "nominal": "oil at 45 degC",
    "drift": "oil drifting over 30-60 degC",
}
PAIRED_FIELDS = {"difference": 0, "lo": 1, "hi": 2}
X0_LIMIT = re.compile(
    r"^(?P<label>\S+): x0 at its upper limit \((?P<limit>[\d.]+)\) on "
    r"(?P<pct>[\d.]+) % of steps$"
)
IDENT = re.compile(
    r"^(?P<policy>\S+) condition identification, mean \|error\| over all "
    r"steps: (?P<rest>.*)$"
)


class GenerateError(ValueError):
    """A template asks for data the snapshot or the bench results do not hold."""


# --------------------------------------------------------------------------- snapshot


def snapshot(report: Path = REPORT) -> list[Path]:
    """Copy the tables' data and the figures of ``report`` into ``docs/``; the paths written."""
    if not (report / "results.csv").is_file():
        return []
    DATA.mkdir(exist_ok=True)
    FIGURES.mkdir(exist_ok=True)
    written = []
    for src, dst in SNAPSHOT.items():
        if (report / src).is_file():
            text = (report / src).read_text(encoding="utf-8")
            if src.endswith(".md"):
                text = "".join(
                    ln for ln in text.splitlines(keepends=True) if not VOLATILE.match(ln)
                )
            _write_if_changed(DATA / dst, text)
            written.append(DATA / dst)
    figures = {**{n: n for n in FIGURE_FILES}, **NESTED_FIGURES}
    for src, name in figures.items():
        if (report / src).is_file():
            if (
                not (FIGURES / name).is_file()
                or (FIGURES / name).read_bytes() != (report / src).read_bytes()
            ):
                shutil.copyfile(report / src, FIGURES / name)
            written.append(FIGURES / name)
    return written


def _write_if_changed(path: Path, text: str) -> bool:
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        return False
    path.write_text(text, encoding="utf-8")
    return True


# --------------------------------------------------------------------------- reading


def read_csv(path: Path) -> list[dict]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def md_table(header, rows, align=None) -> str:
    """A Markdown table; ``align`` one of ``l``/``r`` per column (default left)."""
    align = align or "l" * len(header)
    if len(align) != len(header):
        raise GenerateError(f"table alignment {align!r} does not fit {len(header)} columns")
    sep = ["---:" if a == "r" else "---" for a in align]
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(sep) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _dig(doc, key: str):
    for part in key.split("."):
        if isinstance(doc, list):
            doc = doc[int(part)]
        elif isinstance(doc, dict) and part in doc:
            doc = doc[part]
        else:
            raise GenerateError(f"no {key!r} (at {part!r})")
    return doc


class Data:
    """The snapshot and the bench results, as the templates' functions read them."""

    def __init__(self, data: Path = DATA, bench: Path = BENCH, root: Path = ROOT):
        self.root, self.bench_dir = root, bench
        self.summary = {
            "": read_csv(data / "results.csv"),
            "realistic": read_csv(data / "realistic_results.csv"),
        }
        self.md = {
            "": md_tables((data / "results.md").read_text(encoding="utf-8")),
            "realistic": md_tables((data / "realistic_results.md").read_text(encoding="utf-8")),
        }
        if (data / "spread_results.csv").is_file():  # the history snapshot predates it
            self.summary["spread"] = read_csv(data / "spread_results.csv")
            self.md["spread"] = md_tables((data / "spread_results.md").read_text(encoding="utf-8"))
        self._data = data
        self._history: Data | None = None
        if (data / "ablation.md").is_file():  # the history snapshot keeps the benchmarks only
            ablation = md_tables((data / "ablation.md").read_text(encoding="utf-8"))
            self.ablation_tables = list(ablation[0].values())
            self.ablation_notes = ablation[1]
            text = (data / "ablation.md").read_text(encoding="utf-8")
            self.ablation_footnote = [ln for ln in text.splitlines() if ln.startswith("✗")]
        self._bench: dict[str, dict] = {}
        # ServoTracking's benchmark, ideal ("") and rig sensors ("rig")
        kinds = [
            k for k in ("", "_rig", "_spread") if (data / f"tracking{k}_results.csv").is_file()
        ]
        self.tracking = {k: read_csv(data / f"tracking{k}_results.csv") for k in kinds}
        self.tracking_md = {
            k: md_tables((data / f"tracking{k}_results.md").read_text(encoding="utf-8"))[0]
            for k in kinds
        }

    @property
    def history(self) -> Data:
        """The snapshot of the last commit that benchmarked the retired tuners."""
        if self._history is None:
            self._history = Data(self._data / "history", self.bench_dir, self.root)
        return self._history

    def trow(self, tuner, setting=""):
        for r in self.tracking[setting]:
            if r["tuner"] == tuner:
                return r
        raise GenerateError(f"no tracking row {tuner!r} ({setting or 'ideal'})")

    def tpair(self, tuner, vs, setting=""):
        for r in self.tracking_md[setting]["Paired comparisons"][1:]:
            if r[0] == tuner and r[1] == vs:
                return r
        raise GenerateError(f"no tracking pair {tuner!r} vs {vs!r} ({setting or 'ideal'})")

    # ---- benchmark tables
    def row(self, policy, group, setting=""):
        for r in self.summary[setting]:
            if r["policy"] == policy and r["group"] == group:
                return r
        raise GenerateError(f"no summary row {policy!r} / {group!r} ({setting or 'default'})")

    def groups(self, setting=""):
        return list(dict.fromkeys(r["group"] for r in self.summary[setting]))

    def section(self, heading, setting=""):
        tables = self.md[setting][0]
        for name, rows in tables.items():
            if name.startswith(heading):
                return rows
        raise GenerateError(f"no section {heading!r} in results.md ({setting or 'default'})")

    def first_table(self, setting=""):
        return self.md[setting][0][""]

    def notes(self, setting=""):
        return self.md[setting][1]

    def bench(self, name):
        if name not in self._bench:
            path = self.bench_dir / name
            if not path.is_file():
                raise GenerateError(f"no bench result {path}")
            self._bench[name] = json.loads(path.read_text(encoding="utf-8"))
        return self._bench[name]

    def json(self, rel):
        return json.loads((self.root / rel).read_text(encoding="utf-8"))


# --------------------------------------------------------------------------- formatting


def fmt(value, spec: str = "") -> str:
    if spec.startswith("%"):  # a fraction as a percentage
        return format(100 * float(value), spec[1:]) + " %"
    if spec.startswith("~"):  # the exponent without its zeros: 3.2e-3, not 3.2e-03
        return re.sub(r"e(-?)\+?0*(\d)", r"e\1\2", format(float(value), spec[1:]))
    return format(float(value), spec) if spec else str(value)


def pm(row, metric, digits=2) -> str:
    return f"{float(row[metric]):.{digits}f} ± {float(row[metric + '_ci95']):.{digits}f}"


def policy_name(p):
    return f"{p} (reference)" if p == REFERENCE else p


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


def copied_table(rows, keep=None, align=None) -> str:
    body = [r for r in rows[1:] if keep is None or keep(r)]
    return md_table(rows[0], body, align)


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


# --------------------------------------------------------------------------- speed


def _when(doc) -> str:
    m = doc.get("machine", {})
    when = doc.get("time", "")[:10]
    cpus = m.get("cpus")
    load = m.get("loadavg_1min")
    if load is None and isinstance(m.get("loadavg_at_end"), list):
        load = m["loadavg_at_end"][0]
    bits = [when] if when else []
    if not m and isinstance(doc.get("meta"), dict):  # bench_jax_env.py's first format
        cpus = doc["meta"].get("cpus")
        if doc["meta"].get("load"):
            load = doc["meta"]["load"]  # the 1-, 5- and 15-minute load averages
    if cpus:
        bits.append(f"{cpus} CPUs")
    if isinstance(load, list):
        bits.append(f"load {_range(load, '.1f')}")
    elif load is not None:
        bits.append(f"load {load:.1f}")
    return ", ".join(bits)


def _range(xs, spec) -> str:
    lo, hi = min(xs), max(xs)
    return (
        format(lo, spec)
        if format(lo, spec) == format(hi, spec)
        else f"{format(lo, spec)}-{format(hi, spec)}"
    )


def speed_env_table(d: Data) -> str:
    e = d.bench("env.json")
    t, rounds = e["throughput"], e.get("rounds", {})
    n = e.get("num_envs", 64)
    labels = {
        "single": "single env, `gym.make`, one core",
        "vector": f"native vector env (`gym.make_vec`), {n} envs, one core",
        "sb3_vecenv": f"native SB3 `ServoTuningVecEnv`, {n} envs, one core",
        "sync": f"`SyncVectorEnv` of {n} single envs, one core",
        "vector_all_cores": f"native vector env, {n} envs, all cores",
    }
    rows = []
    for k, label in labels.items():
        if k not in t:
            continue
        r = rounds.get(k)
        rows.append([label, f"{t[k]:,.0f}", _range(r, ",.0f") if r else ""])
    rows.append([f"vector / Sync, {n} envs", f"{e['ratio_vector_over_sync']:.1f}x", ""])
    return md_table(["what", "env-steps/s (median round)", "rounds"], rows, "lrr")


def speed_decomp_table(d: Data) -> str:
    r = d.bench("env.json")["ratio_decomposition"]
    rows = [
        ["`P1`: the plant alone, per env-step", f"{r['plant_alone_us_per_env']:.1f} us"],
        [
            "`Pv`: the plant in the 64-plant batch, per env-step",
            f"{r['plant_batch_us_per_env']:.1f} us",
        ],
        ["`S`: a Sync env-step", f"{r['sync_us_per_env']:.1f} us"],
        ["`V`: a vector env-step", f"{r['vector_us_per_env']:.1f} us"],
        ["`Rp = P1 / Pv`: the plant's batch gain", f"{r['plant_gain']:.1f}x"],
        ["`Ro = (S - P1) / (V - Pv)`: everything else's gain", f"{r['rest_gain']:.1f}x"],
        [
            "`s = P1 / S`: the plant's share of a Sync step",
            f"{100 * r['plant_share_of_sync']:.0f} %",
        ],
        [
            "`S / Pv`: vector / Sync if the vector env cost nothing but its plant",
            f"{d.bench('env.json')['amdahl_ratio_bound']:.1f}x",
        ],
    ]
    return md_table(["", "measured"], rows, "lr")


def speed_analysis_table(d: Data) -> str:
    z, b = d.bench("bench_zone.json"), d.bench("bench_bode.json")
    rows = [
        [
            "master graph: 10 `p_r`, both boundaries, `0.15 + 0.1 sin`, `t_l` 0.058, "
            "computed in a warm process (`bench_zone.py`)",
            f"{z['median_s']:.2f} s",
            _range(z["times_s"], ".2f") + " s",
            _when(z),
        ]
    ]
    if "process_times_s" in z:  # the CLI as a whole process: what the user waits for
        rows.insert(
            0,
            [
                "`python -m servo_env.cli.zone`, the master-graph command as a whole "
                "process (start-up, imports, numba cache, compute)",
                f"{z['process_median_s']:.2f} s",
                _range(z["process_times_s"], ".2f") + " s",
                _when(z),
            ],
        )
    if "floor_times_s" in z:  # what the command cannot go below: its third-party imports
        rows.insert(
            1,
            [
                "its floor: a process that only imports what the command needs ("
                + ", ".join(f"`{m}`" for m in z["floor_modules"])
                + ")",
                f"{z['floor_median_s']:.2f} s",
                _range(z["floor_times_s"], ".2f") + " s",
                _when(z),
            ],
        )
    c = b["config"]
    rows.append(
        [
            f"Bode sweep, {c['n_freq']} frequencies `w*` {c['w_min']:g}-{c['w_max']:g}, "
            "conventional, in a warm process (`bench_bode.py`)",
            f"{b['median_s'] * 1000:.1f} ms",
            _range([t * 1000 for t in b["times_s"]], ".1f") + " ms",
            _when(b),
        ]
    )
    return md_table(["what", "median", "runs", "measured"], rows, "lrrl")


def speed_against_table(d: Data) -> str:
    """This checkout against another, side by side: the vector env and the zone CLI."""
    a, z = d.bench("against.json"), d.bench("bench_zone.json")
    others = [k for k in a["median"] if k != "this checkout"]
    rows = []
    for name in ["this checkout", *others]:
        r = a["rounds"][name]
        proc = z["process_times_s"] if name == "this checkout" else z.get("against", {}).get(name)
        rows.append(
            [
                name,
                f"{a['median'][name]:,.0f}",
                _range(r, ",.0f"),
                "" if not proc else f"{statistics.median(proc):.2f} s",
            ]
        )
    head = [
        "checkout",
        f"vector env, {a['envs']} envs, one core: env-steps/s (median)",
        "rounds",
        "`servo_env.cli.zone` master graph as a process (median)",
    ]
    return md_table(head, rows, "lrrr")


def speed_plant_table(d: Data) -> str:
    p = d.bench("bench_plant.json")
    rows = []
    for r in p["rows"]:
        if r["plants"] == p["config"]["n_batch"] and r["speedup_of_batch"] == 1.0:
            base = r
    for r in p["rows"]:
        ratio = base["plant_tstar_per_s"] / r["plant_tstar_per_s"]
        rows.append(
            [
                r["method"],
                f"{r['wall_per_plant_ms']:.3f} ms",
                f"{ratio:.1f}x" if ratio < 10 else f"{ratio:.0f}x",
            ]
        )
    return md_table(
        ["integration", "wall time per plant", "batch (all threads) faster by"], rows, "lrr"
    )


def speed_atlas_table(d: Data) -> str:
    full = d.bench("bench_atlas_full.json")
    names = {"coarse": "coarse grid", "default": "default grid (shipped)"}
    rows = []
    for key, s in full.get("full_build_s", {}).items():
        grid, method, model = key.split("/")
        model = {"thesis": "thesis's equations", "floor": "vacuum floor"}.get(model, model)
        rows.append([names.get(grid, grid), method, model, f"{s:.0f} s"])
    return (
        md_table(["atlas", "peak search", "model", "build, serial"], rows, "lllr")
        + f"\n\nMeasured {_when(full)} (`bench_atlas.py --full`)."
    )


def speed_atlas_pairs_table(d: Data) -> str:
    a = d.bench("bench_atlas.json")
    rows = [
        [
            m,
            f"{a['median_s'][m]:.2f} s",
            f"{1000 * a['median_s'][m] / a['pairs']:.2f} ms",
            f"{a['dense_err_max_db'][m]:.4f} dB",
        ]
        for m in a["median_s"]
    ]
    return md_table(
        ["peak search", f"{a['pairs']:,} pairs (median)", "per pair", "peak vs dense dwell, worst"],
        rows,
        "lrrr",
    )


def speed_cost_table(d: Data) -> str:
    c = d.bench("bench_atlas_cost.json")
    names = {"shipped": "the shipped atlas", "other": f"`{Path(c.get('other', 'other')).name}`"}
    rows = [
        [
            f"{names.get(k, k)} ({c['pairs'][k]:,} pairs)",
            f"{c['median'][k]:,.0f}",
            _range(c["rates"][k], ",.0f"),
        ]
        for k in c["median"]
    ]
    return md_table(
        ["vector env, 64 envs, one core, scored by", "env-steps/s (median)", "rounds"], rows, "lrr"
    )


CONTROLLERS = {
    "onnx": "the ONNX policy (`python -m agents.export onnx`, onnxruntime)",
    "torch": "the same policy in torch (`LearnedPolicy`: SB3's stack, normalisation, predict)",
    "zone-mpc": "`zone-mpc` (identification, atlas, 8-step plan)",
    "zone-adaptive": "`zone-adaptive` (identification, atlas)",
}


def speed_controller_table(d: Data) -> str:
    """``bench_controller.py``: per control step of one plant, latency, memory and files."""
    doc = d.bench("bench_controller.json")
    rows = [
        [
            CONTROLLERS.get(k, k),
            f"{v['wall']['p50_us']:,.0f} us",
            f"{v['wall']['p99_us']:,.0f} us",
            f"{v['cpu']['p99_us']:,.0f} us",
            f"{v['preempted_steps']:,} of {v['steps']:,}",
            f"{v['peak_rss_mb']:,.0f} MB",
            f"{sum(v['files_bytes'].values()) / 1e6:.2f} MB",
        ]
        for k, v in doc["controllers"].items()
    ]
    head = ["controller", "p50", "p99", "p99 of CPU time", "calls preempted"]
    head += ["process peak RSS", "files it reads"]
    return md_table(head, rows, "lrrrrrr") + f"\n\nThe policy: `{doc['run']}`."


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


# --------------------------------------------------------------------------- JAX twin

# The tolerances of tests/test_jax_twin.py's agreement test (its constants, not measured).
JAX_TARGETS = {
    "reward": "1e-6",
    "episode_reward": "1e-4",
    "margin": "0.003 dB",
    "obs": "1e-6 at 99 %",
    "obs_all": "1e-3",
}


def _jax_pairs(d: Data) -> list[tuple[dict, dict]]:
    """``jax_env.json``'s rows as (JAX twin, numba) pairs of the same cores and envs."""
    rows = d.bench("jax_env.json")["rows"]
    numba = {(r["cores"], r["envs"]): r for r in rows if r["backend"] == "numba"}
    pairs = [(r, numba.get((r["cores"], r["envs"]))) for r in rows if r["backend"] == "jax"]
    if not pairs or any(n is None for _, n in pairs):
        raise GenerateError("jax_env.json: every JAX row needs a numba row of its cores and envs")
    return pairs


def jax_speed_table(d: Data) -> str:
    """Env-steps/s of the JAX twin and the numba vector env, and numba's over the twin's."""
    rows = [
        [
            j["cores"],
            f"{j['envs']:,}",
            f"{j['steps_per_s']:,.0f}",
            f"{j['compile_s']:.0f} s",
            f"{n['steps_per_s']:,.0f}",
            f"{n['steps_per_s'] / j['steps_per_s']:.1f}",
        ]
        for j, n in _jax_pairs(d)
    ]
    head = ["cores", "envs", "JAX twin: env-steps/s", "compile", "numba: env-steps/s"]
    return md_table([*head, "numba / JAX"], rows, "rrrrrr")


def jax_slower(d: Data, cores) -> str:
    """The range over the env counts of numba's env-steps/s over the twin's, on ``cores``."""
    ratios = [
        n["steps_per_s"] / j["steps_per_s"] for j, n in _jax_pairs(d) if j["cores"] == int(cores)
    ]
    if not ratios:
        raise GenerateError(f"jax_env.json has no rows on {cores} cores")
    return _range(ratios, ".1f")


def jax_best(d: Data, backend: str, cores) -> str:
    """``backend``'s best env-steps/s on ``cores`` over the env counts, and at how many envs."""
    rows = [r for r in d.bench("jax_env.json")["rows"] if r["backend"] == backend]
    rows = [r for r in rows if r["cores"] == int(cores)]
    if not rows:
        raise GenerateError(f"jax_env.json has no {backend} rows on {cores} cores")
    best = max(rows, key=lambda r: r["steps_per_s"])
    return f"{best['steps_per_s']:,.0f} env-steps/s at {best['envs']:,} envs"


def jax_rate(d: Data, cores, envs) -> str:
    """The twin's env-steps/s on ``cores`` at ``envs`` envs (jax_env.json)."""
    for r in d.bench("jax_env.json")["rows"]:
        if r["backend"] == "jax" and r["cores"] == int(cores) and r["envs"] == int(envs):
            return f"{r['steps_per_s']:,.0f}"
    raise GenerateError(f"jax_env.json has no JAX row of {cores} cores and {envs} envs")


def jax_need(d: Data, cores, target: float = 3.0) -> str:
    """How many times its best throughput the twin needs to reach ``target`` x numba's."""
    return f"{target / _jax_best_over_numba(d, cores):.0f}"


def _jax_best_over_numba(d: Data, cores) -> float:
    def best(backend):
        rows = d.bench("jax_env.json")["rows"]
        rates = [
            r["steps_per_s"] for r in rows if r["backend"] == backend and r["cores"] == int(cores)
        ]
        if not rates:
            raise GenerateError(f"jax_env.json has no {backend} rows on {cores} cores")
        return max(rates)

    return best("jax") / best("numba")


def jax_best_ratio(d: Data, cores) -> str:
    """The twin's best env-steps/s on ``cores`` over the numba env's best there."""
    return f"{_jax_best_over_numba(d, cores):.2f}"


def jax_agreement_table(d: Data, name: str = "jax_agreement.json") -> str:
    """The twin's largest differences from the numba env (``tests/jax_twin_helpers.py``)."""
    a = d.bench(name)
    rows = [
        ["a step's reward", f"{fmt(a['reward'], '~.1e')}", JAX_TARGETS["reward"]],
        ["an episode's return", fmt(a["episode_reward"], "~.1e"), JAX_TARGETS["episode_reward"]],
        ["zone margin", fmt(a["margin"], "~.1e") + " dB", JAX_TARGETS["margin"]],
        [
            f"observations, at {fmt(a['obs_within_1e-6'], '%.1f')} of the steps",
            "≤ 1e-6",
            JAX_TARGETS["obs"],
        ],
        [
            f"observations, at the other {a['steps_beyond_1e-6']:,} of {a['steps']:,} steps",
            fmt(a["obs"], "~.1e"),
            JAX_TARGETS["obs_all"],
        ],
    ]
    return md_table(["", "largest difference", "test's tolerance"], rows, "lrr")


def jax_combos_table(d: Data, name: str = "jax_agreement.json") -> str:
    """The agreement per setting and policy: largest differences, steps beyond 1e-6."""
    rows = [
        [
            k.replace("/", ", "),
            c["episodes"],
            f"{fmt(c['reward'], '~.1e')}",
            f"{fmt(c['margin'], '~.1e')} dB",
            f"{fmt(c['obs'], '~.1e')}",
            c["steps_beyond_1e-6"],
        ]
        for k, c in d.bench(name)["combos"].items()
    ]
    head = ["setting, policy", "episodes", "reward", "zone margin", "observations"]
    return md_table([*head, "steps with observations beyond 1e-6"], rows, "lrrrrr")


def speed_spread_table(d: Data) -> str:
    """``bench_spread.py``: each env's vector step with the plant spread off and on."""
    doc = d.bench("spread.json")
    rows = [
        [
            f"`{ENV_IDS[k]}`",
            f"{v['off']:,.0f}",
            f"{v['on']:,.0f}",
            f"{doc['ratio_on_off'][k]:.3f}",
            f"{doc['target_env_steps_per_s']:,.0f}",
        ]
        for k, v in doc["env_steps_per_s"].items()
    ]
    head = ["env", "spread off, env-steps/s", "spread on", "on / off", "target (on)"]
    return md_table(head, rows, "lrrrr")


ENV_IDS = {"tuning": ENV_ID, "tracking": TRACKING_ID}  # bench_spread.py's keys


TABLES = {
    "headline": lambda d: headline_table(d),
    "headline_setting": lambda d, setting="ideal": setting_headline_table(d, setting),
    "datasets": datasets_table,
    "summary": lambda d, g="all": summary_table(d, g),
    "realistic": lambda d, g="all": summary_table(d, g, "realistic"),
    "aggregate": lambda d, g="all": aggregate_table(d, g),
    "paired": lambda d, g="all": paired_table(d, g),
    "realistic_paired": lambda d, g="all": paired_table(d, g, "realistic"),
    "oracle": lambda d: oracle_table(d),
    "realistic_oracle": lambda d: oracle_table(d, "realistic"),
    "gap": lambda d, g="all": gap_table(d, g),
    "realistic_gap": lambda d, g="all": gap_table(d, g, "realistic"),
    "x0_limits": lambda d: x0_limit_table(d),
    "realistic_x0_limits": lambda d: x0_limit_table(d, "realistic"),
    "spread": lambda d, g="all": summary_table(d, g, "spread"),
    "spread_paired": lambda d, g="all": paired_table(d, g, "spread"),
    "spread_gap": lambda d, g="all": gap_table(d, g, "spread"),
    "spread_cost": lambda d: spread_cost_table(d),
    "ablation": ablation_table,
    "sensitivity": lambda d: sensitivity_table(d),
    "speed_env": speed_env_table,
    "speed_decomposition": speed_decomp_table,
    "speed_analysis": speed_analysis_table,
    "speed_plant": speed_plant_table,
    "speed_against": speed_against_table,
    "speed_atlas": speed_atlas_table,
    "speed_atlas_pairs": speed_atlas_pairs_table,
    "speed_atlas_cost": speed_cost_table,
    "speed_controller": speed_controller_table,
    "tracking": lambda d: tracking_table(d),
    "tracking_rig": lambda d: tracking_table(d, "_rig"),
    "tracking_pairs": lambda d: tracking_pairs_table(d),
    "tracking_rig_pairs": lambda d: tracking_pairs_table(d, "_rig"),
    "tracking_spread": lambda d: tracking_table(d, "_spread"),
    "tracking_spread_pairs": lambda d: tracking_pairs_table(d, "_spread"),
    "tracking_spread_cost": lambda d: tracking_spread_cost_table(d),
    "speed_tracking": lambda d: speed_tracking_table(d),
    "speed_spread": speed_spread_table,
    "jax_speed": jax_speed_table,
    "jax_agreement": jax_agreement_table,
    "jax_combos": jax_combos_table,
}


def _note(d: Data, prefix: str, setting: str = "") -> str:
    for line in d.notes(setting):
        if line.startswith(prefix):
            return line[len(prefix) :].strip()
    raise GenerateError(f"no note starting with {prefix!r} in results.md")


def speed_tracking_table(d: Data) -> str:
    doc = d.bench("tracking.json")
    rows = []
    for k, v in doc["median"].items():
        target = f"{doc['target']:.0f}" if k.startswith("tracking") else "-"
        rows.append([k, f"{v:.0f}", _range(doc["rounds"][k], ".0f"), target])
    return md_table(["env", "env-steps/s (median)", "rounds", "target"], rows, "lrrr")


def tracking_table(d: Data, setting="") -> str:
    return copied_table(d.tracking_md[setting]["Per tuner"], align="lrlllrr")


def tracking_pairs_table(d: Data, setting="") -> str:
    return copied_table(d.tracking_md[setting]["Paired comparisons"], align="llllrl")


TRACKING_PAIR_FIELDS = {"diff": 2, "p": 3, "prob": 4, "wins": 5}


def tracking_pair(d: Data, tuner, vs, field, setting=""):
    """A cell of the tracking benchmark's paired table; ``diff`` is its mean difference."""
    cell = d.tpair(tuner, vs, setting)[TRACKING_PAIR_FIELDS[field]]
    return cell.split(" [")[0] if field == "diff" else cell


def wilcoxon_exact(d: Data, setting: str, policy: str, vs: str, metric: str = "episode_reward"):
    """The paired Wilcoxon p of ``policy`` against ``vs``, to 4 places, from the episodes.

    ``results.md`` prints p to two significant digits, which cannot tell 0.0501 from a
    target of 0.05: this recomputes it (``agents.benchmark.stats.paired``, as
    ``evaluate.py`` does) from the snapshot's ``SETTING_episodes.csv``, per episode the
    mean over a learned tuner's seeds.
    """
    import numpy as np

    from agents.benchmark.stats import paired

    name = "episodes.csv" if setting == "ideal" else f"{setting}_episodes.csv"
    with (d._data / name).open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))

    def runs(p):
        mine = [r for r in rows if r["policy"] == p]
        if not mine:
            raise GenerateError(f"{name} has no episodes of {p}")
        labels = sorted({r["run"] for r in mine})
        return np.array(
            [
                [
                    float(r[metric])
                    for r in sorted(mine, key=lambda r: int(r["episode"]))
                    if r["run"] == lab
                ]
                for lab in labels
            ]
        )

    return f"{paired(runs(policy), runs(vs))['p_wilcoxon']:.4f}"


def _track_planner():
    from agents.baselines import track_planner

    return track_planner


def tracking_bound(d: Data, setting: str = "") -> str:
    """The tracking report's sentence on its bound, from the snapshot's ``bound.json``."""
    from agents.benchmark.tracking import bound_note

    setting = "" if setting in ("", "ideal") else f"_{setting.lstrip('_')}"
    return bound_note(d.json(f"docs/data/tracking{setting}_bound.json"))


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


def tracking_spread_cost_table(d: Data) -> str:
    """ServoTracking's: each tuner's mean return with the rig's sensors, then with the spread."""
    rows = []
    for r in d.tracking["_spread"]:
        k = r["tuner"]
        try:
            base = float(d.trow(k, "_rig")["mean"])
        except GenerateError:
            continue
        rows.append(
            [
                f"`{k}`",
                fmt(base, ".1f"),
                fmt(r["mean"], ".1f"),
                format(float(r["mean"]) - base, "+.1f"),
                fmt(d.trow(k, "_rig")["gap_closed"], ".2f"),
                fmt(r["gap_closed"], ".2f"),
            ]
        )
    head = [
        "tuner",
        "return, rig sensors",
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


def _table(d, name, *args):
    if name not in TABLES:
        raise GenerateError(f"unknown table {name!r}; known: {sorted(TABLES)}")
    return TABLES[name](d, *args)


def _bench_value(d, name, key, spec="", scale="1"):
    return fmt(float(_dig(d.bench(name), key)) * float(scale), spec)


def _bench_range(d, name, key, spec="", scale="1"):
    return _range([float(x) * float(scale) for x in _dig(d.bench(name), key)], spec)


def _bench_ratio(d, name, num, den, spec=".1f"):
    doc = d.bench(name)
    return fmt(float(_dig(doc, num)) / float(_dig(doc, den)), spec)


def _bench_change(d, name, new, old, spec=".1f"):
    """``new`` relative to ``old`` in per cent, signed."""
    doc = d.bench(name)
    return format(100 * (float(_dig(doc, new)) / float(_dig(doc, old)) - 1), "+" + spec) + " %"


FUNCTIONS = {
    # {{ table NAME [ARG] }}: a whole table
    "table": _table,
    # {{ s POLICY GROUP METRIC [FMT] }}: a summary mean (results.csv); rs: realistic setting
    "s": lambda d, p, g, m, spec="": fmt(d.row(p, g)[m], spec),
    "rs": lambda d, p, g, m, spec="": fmt(d.row(p, g, "realistic")[m], spec),
    "ss": lambda d, p, g, m, spec="": fmt(d.row(p, g, "spread")[m], spec),
    # {{ n POLICY GROUP }}: episodes; {{ runs POLICY }}; rruns: realistic
    "n": lambda d, p, g: d.row(p, g)["episodes"],
    "runs": lambda d, p: d.row(p, "all")["runs"],
    "rruns": lambda d, p: d.row(p, "all", "realistic")["runs"],
    # {{ p POLICY VS GROUP METRIC FIELD }}: a paired comparison (results.md)
    "p": lambda d, *a: paired_value(d, *a),
    "rp": lambda d, *a: paired_value(d, *a, setting="realistic"),
    "sp": lambda d, *a: paired_value(d, *a, setting="spread"),
    # {{ o POLICY GROUP time|margin }}: fraction of the oracle's (results.md)
    "o": lambda d, p, g, m="time": oracle_fraction(d, p, g, m),
    "ro": lambda d, p, g, m="time": oracle_fraction(d, p, g, m, "realistic"),
    # {{ g POLICY GROUP [gap|interval|above] }}: the gap closed to the planner; rg: realistic
    "sensitivity_conditions": lambda d: len(_sensitivity(d)["conditions"]),
    "sensitivity_tunings": lambda d: math.prod(
        len(_sensitivity(d)[k]) for k in ("x0_grid", "p_r_grid")
    ),
    "g": lambda d, p, g, f="gap": gap_value(d, p, g, f),
    "rg": lambda d, p, g, f="gap": gap_value(d, p, g, f, "realistic"),
    "sg": lambda d, p, g, f="gap": gap_value(d, p, g, f, "spread"),
    # {{ x0lim POLICY }}: steps at x0's upper limit (a range over seeds)
    "x0lim": lambda d, p: x0_limit(d, p),
    "rx0lim": lambda d, p: x0_limit(d, p, "realistic"),
    # {{ ident POLICY KEY }}: the run's condition-identification error
    "ident": lambda d, p, k: ident(d, p, k),
    "rident": lambda d, p, k: ident(d, p, k, "realistic"),
    # {{ b FILE KEY [FMT] [SCALE] }}, {{ brange ... }}, {{ bratio FILE NUM DEN [FMT] }},
    # {{ bchange FILE NEW OLD [FMT] }}, {{ bwhen FILE }}: bench/results/FILE
    "b": _bench_value,
    "brange": _bench_range,
    "bratio": _bench_ratio,
    "bchange": _bench_change,
    "bwhen": lambda d, name: _when(d.bench(name)),
    # {{ jaxslower CORES }}: numba's env-steps/s over the JAX twin's on CORES (jax_env.json)
    "jaxslower": jax_slower,
    # {{ jaxbest BACKEND CORES }}: a backend's best env-steps/s and its env count
    "jaxbest": jax_best,
    # {{ jaxbestratio CORES }}: the twin's best env-steps/s over numba's best, on CORES
    "jaxbestratio": jax_best_ratio,
    # {{ jaxrate CORES ENVS }}: the twin's env-steps/s there; {{ jaxneed CORES }}: the
    # factor it needs to reach 3x numba's best
    "jaxrate": jax_rate,
    "jaxneed": jax_need,
    # {{ note PREFIX... }}: the note of results.md that starts with PREFIX (less the prefix)
    "note": lambda d, *prefix: _note(d, " ".join(prefix)),
    "rnote": lambda d, *prefix: _note(d, " ".join(prefix), "realistic"),
    "snote": lambda d, *prefix: _note(d, " ".join(prefix), "spread"),
    # {{ t TUNER FIELD [FMT] }}: the tracking benchmark's results.csv; trig: rig sensors
    "t": lambda d, k, f, spec="": fmt(d.trow(k)[f], spec),
    "trig": lambda d, k, f, spec="": fmt(d.trow(k, "_rig")[f], spec),
    # {{ tp TUNER VS diff|p|prob|wins }}: its paired table; tprig: rig sensors
    "tp": lambda d, k, vs, f: tracking_pair(d, k, vs, f),
    "tprig": lambda d, k, vs, f: tracking_pair(d, k, vs, f, "_rig"),
    "tspread": lambda d, k, f, spec="": fmt(d.trow(k, "_spread")[f], spec),
    "tpspread": lambda d, k, vs, f: tracking_pair(d, k, vs, f, "_spread"),
    # {{ wexact SETTING POLICY VS [METRIC] }}: a paired Wilcoxon p to 4 places (episodes.csv)
    "wexact": wilcoxon_exact,
    # {{ tbound [SETTING] }}: the tracking benchmark's check of its bound (bound.json)
    "tbound": lambda d, setting="": tracking_bound(d, setting),
    # {{ track_beam }}: track-planner's branches per episode
    "track_beam": lambda d: _track_planner().BEAM,
    # {{ was FUNCTION ARGS... }}: FUNCTION on the history snapshot (docs/data/history/)
    "was": lambda d, name, *args: FUNCTIONS[name](d.history, *args),
    # {{ retired }}: the retired tuners' table (docs/data/history/retired.json)
    "retired": lambda d: retired_table(d),
    # {{ j PATH KEY [FMT] [SCALE] }}: a JSON file of the repository
    "j": lambda d, path, key, spec="", scale="1": fmt(
        float(_dig(d.json(path), key)) * float(scale), spec
    ),
}
PLACEHOLDER = re.compile(r"\{\{\s*(.*?)\s*\}\}")


def render(text: str, d: Data, where: str = "") -> str:
    def sub(m):
        name, *args = m[1].split()
        if name not in FUNCTIONS:
            raise GenerateError(f"{where}: unknown placeholder {m[0]!r}")
        try:
            value = str(FUNCTIONS[name](d, *args))
        except (GenerateError, KeyError, IndexError, TypeError, ValueError) as exc:
            raise GenerateError(f"{where}: {m[0]}: {exc}") from exc
        # A placeholder alone on an indented line (a tab's content) indents all its lines.
        before = m.string[m.string.rfind("\n", 0, m.start()) + 1 : m.start()]
        if before and not before.strip():
            value = value.replace("\n", "\n" + before)
        return value

    return PLACEHOLDER.sub(sub, text)


# --------------------------------------------------------------------------- outputs


def banner(template: Path) -> str:
    rel = template.relative_to(ROOT).as_posix()
    return (
        f"<!-- Generated by docs/generate.py from {rel} and the data it names: edit "
        "those, then run `make docs`. -->\n\n"
    )


def _between(current: str, start: str, end: str, table: str) -> str:
    if start not in current or end not in current:
        raise GenerateError(f"README.md lacks the markers {start} / {end}")
    head, rest = current.split(start, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{start}\n{table}\n{end}{tail}"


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


def _minutes(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m} min {s} s" if m else f"{s} s"


def _loop_time(loops: dict, name: str) -> str:
    """A loop's wall time from ``loops.json``; a loop not measured, or failed, says so."""
    run = loops.get(name)
    if run is None or run.get("returncode", 0) != 0:
        return "not measured yet (bench/loops.py)"
    return _minutes(run["seconds"])


def readme_paths(d: Data) -> str:
    """The README's three paths, each with its command and its measured time.

    From ``bench/results/loops.json`` (``bench/loops.py``), ``env.json`` (``make bench``)
    and the shipped PPO seed's ``train_stats.json``.
    """
    loops, env = d.bench("loops.json"), d.bench("env.json")
    train = json.loads((ROOT / "agents/data/ppo/s1/train_stats.json").read_text())
    rate = env["throughput"]["vector"]
    return f"""## Use the environment

```bash
make install   # {_loop_time(loops, "install")}: .venv, the project, torch (CPU)
```

```python
import gymnasium as gym
import servo_env  # registers servo_env/ServoTuning-v1 and servo_env/ServoTracking-v0

env = gym.make("servo_env/ServoTuning-v1")  # 200 steps of 0.1 s
obs, info = env.reset(seed=0)  # 66 normalised samples of speed, pressures and command
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
info["zone_margin_db"], info["condition"], info["tuning"]
venv = gym.make_vec("servo_env/ServoTuning-v1", num_envs=64)  # the native batched env
```

The action `Box(-1, 1, (2,))` sets `x0` and `p_r`; the reward is the zone margin
`min(G - G_c, P_c - P)` in dB of the applied tuning, less its travel. The batched env
steps {rate:,.0f} env-steps/s on one core at {env["num_envs"]} envs
([Speed](docs/speed.md)); [The environment](docs/env.md) documents every element.

## Train a tuner

```bash
.venv/bin/servo-train --algo ppo --seed 1 --out runs/ppo_s1
.venv/bin/servo-evaluate --policies zone-adaptive,zone-mpc,mine=runs/ppo_s1 --out runs/eval
```

The shipped `ppo` seed 1 took {train["seconds"] / 60:.0f} min for its
{train["timesteps"]:,} env steps; [Training](docs/training.md) trains every shipped
tuner, each named once in the registry (`agents/common/registry.py`).

## Quickstart: reproduce the benchmark, run the tests

```bash
make run
make test
```

`make run` writes every table and figure into `report/` ({_loop_time(loops, "run")});
`make test` runs ruff, import-linter, mypy, the tests and the docs build
({_loop_time(loops, "test")}). CI runs `make test` on a fresh clone."""


def readme_text(d: Data, current: str) -> str:
    text = _between(current, START, END, headline_table(d))
    text = _between(text, PATHS_START, PATHS_END, readme_paths(d))
    return _between(text, TRACKING_START, TRACKING_END, tracking_headline_table(d))


def outputs(d: Data | None = None) -> dict[Path, str]:
    """Every generated file and the text it should hold."""
    d = d or Data()
    out = {}
    for t in sorted(TEMPLATES.glob("*.md")):
        out[DOCS / t.name] = banner(t) + render(t.read_text(encoding="utf-8"), d, t.name)
    out[README] = readme_text(d, README.read_text(encoding="utf-8"))
    return out


def stale(d: Data | None = None) -> dict[Path, str]:
    """The generated files that differ from what ``outputs`` makes: ``{path: diff}``."""
    bad = {}
    for path, text in outputs(d).items():
        have = path.read_text(encoding="utf-8") if path.is_file() else ""
        if have != text:
            bad[path] = "".join(
                difflib.unified_diff(
                    have.splitlines(keepends=True),
                    text.splitlines(keepends=True),
                    str(path.relative_to(ROOT)),
                    "generated",
                    n=1,
                )
            )
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if a generated file is out of date",
    )
    ap.add_argument(
        "--no-snapshot",
        action="store_true",
        help="leave docs/data/ as it is, even if report/ exists",
    )
    args = ap.parse_args(argv)
    if args.check:
        bad = stale()
        for diff in bad.values():
            sys.stdout.write(diff)
        if bad:
            print(
                f"out of date: {', '.join(str(p.relative_to(ROOT)) for p in bad)}; run `make docs`"
            )
        return 1 if bad else 0
    copied = [] if args.no_snapshot else snapshot()
    print(
        f"snapshot: {len(copied)} files from report/"
        if copied
        else "snapshot: docs/data/ used as it is"
    )
    for path, text in outputs().items():
        if _write_if_changed(path, text):
            print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
