"""Where the docs' data lives, and how the generator reads and formats it.

The paths of the snapshot and the bench results, :class:`Data` (the snapshot's
summaries, reports and tables as the templates' functions read them), and the
formatting every table shares (:func:`fmt`, :func:`md_table`).
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

from agents.benchmark.markdown import md_tables
from agents.common import metrics

ROOT = Path(__file__).resolve().parents[2]  # docs/docsgen/data.py -> the repository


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


class GenerateError(ValueError):
    """A template asks for data the snapshot or the bench results do not hold."""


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


def copied_table(rows, keep=None, align=None) -> str:
    body = [r for r in rows[1:] if keep is None or keep(r)]
    return md_table(rows[0], body, align)


def _note(d: Data, prefix: str, setting: str = "") -> str:
    for line in d.notes(setting):
        if line.startswith(prefix):
            return line[len(prefix) :].strip()
    raise GenerateError(f"no note starting with {prefix!r} in results.md")
