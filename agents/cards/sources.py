"""What a card is made from: a shipped run folder and the committed benchmark snapshot.

The snapshot is ``docs/data/`` (``docs/generate.py`` copies it from ``make run``'s
``report/``): ``results.csv`` / ``realistic_results.csv``, one row per policy and group
with each metric's mean and 95 % half-width, and ``results.md`` / ``realistic_results.md``,
whose tables (paired comparisons, fractions of the oracle's) and closing notes (which
model each label is, which labels pool into one policy, the steps at ``x0``'s limit) a
card quotes.  ``report/episodes.csv`` has per-seed figures but is not committed, so a
seed's card shows its policy's pooled figures and says so.
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from agents.benchmark.markdown import find_row, md_tables
from agents.common import registry
from agents.common.paths import DATA, PACKAGE_ROOT
from agents.runs.errors import RunError
from agents.runs.history import HISTORY_FILE, read_history
from agents.runs.model_set import RunInfo, check_set, model_set

SNAPSHOT = PACKAGE_ROOT / "docs" / "data"
# setting -> (summary CSV, Markdown report) in the snapshot
SETTINGS = {
    "default": ("results.csv", "results.md"),
    "realistic": ("realistic_results.csv", "realistic_results.md"),
    "spread": ("spread_results.csv", "spread_results.md"),
}
# setting -> (its section of docs/benchmark.md, of docs/findings.md): the cards' links
SECTIONS = {
    "realistic": ("the-realistic-setting", "the-realistic-setting"),
    "spread": ("the-plant-spread", "when-the-model-is-wrong-what-the-spread-costs"),
}
MODEL_NOTE = re.compile(
    r"^(?P<label>\S+): (?P<algo>\w+) (?P<path>\S+), env options (?P<env>\{.*\})$"
)
X0_NOTE = re.compile(
    r"^(?P<label>\S+): x0 at its upper limit \((?P<limit>[\d.]+)\) on (?P<pct>[\d.]+) % of steps$"
)
TARGETS = re.compile(r"targets: time in zone >= (?P<time>[\d.]+) %, margin >= (?P<margin>[\d.]+) %")


class CardError(ValueError):
    """A card needs data that the run folder or the snapshot does not hold."""


@dataclass
class Benchmark:
    """One setting's results in the snapshot (``default``, ``realistic`` or ``spread``)."""

    setting: str
    rows: list[dict]
    tables: dict[str, list[list[str]]]
    notes: list[str]
    text: str
    csv_name: str

    @classmethod
    def read(cls, setting: str, snapshot: Path = SNAPSHOT) -> Benchmark:
        """The snapshot's files for ``setting``."""
        csv_name, md_name = SETTINGS[setting]
        with (snapshot / csv_name).open(newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        text = (snapshot / md_name).read_text(encoding="utf-8")
        tables, notes = md_tables(text)
        return cls(setting, rows, tables, notes, text, csv_name)

    @property
    def metrics(self) -> list[str]:
        """The metrics of the summary CSV, in its column order."""
        return [k for k in self.rows[0] if k + "_ci95" in self.rows[0]]

    def row(self, policy: str, group: str) -> dict:
        """The summary row of ``policy`` in ``group``."""
        for r in self.rows:
            if r["policy"] == policy and r["group"] == group:
                return r
        raise CardError(f"{self.csv_name} has no row {policy!r} / {group!r}")

    def groups(self, policy: str) -> list[str]:
        """The groups of ``policy``'s rows, in the file's order."""
        return [r["group"] for r in self.rows if r["policy"] == policy]

    def section(self, prefix: str) -> list[list[str]]:
        """The rows (header first) of the first table under a heading starting ``prefix``."""
        for name, rows in self.tables.items():
            if name.startswith(prefix):
                return rows
        raise CardError(f"no section {prefix!r} in {self.setting} results")

    def models(self) -> dict[str, str]:
        """``{model path as given: label}`` from the notes that name each label's model."""
        return {m["path"]: m["label"] for n in self.notes if (m := MODEL_NOTE.match(n))}

    def pooled(self) -> dict[str, list[str]]:
        """``{policy: its labels}`` for the policies whose seeds are pooled."""
        out: dict[str, list[str]] = {}
        for n in self.notes:
            if n.startswith("Pooled runs: "):
                for part in n.removeprefix("Pooled runs: ").split("; "):
                    policy, _, labels = part.partition(": ")
                    out[policy] = labels.split(", ")
        return out

    def x0_limit(self, label: str) -> tuple[str, str]:
        """``(limit, percent of steps)`` at ``x0``'s upper limit for ``label``, as noted."""
        for n in self.notes:
            m = X0_NOTE.match(n)
            if m and m["label"] == label:
                return m["limit"], m["pct"]
        raise CardError(f"no x0-limit note for {label!r} in {self.setting} results")

    def oracle_fraction(self, policy: str, group: str) -> tuple[str, str]:
        """The cells ``(time in zone / oracle, margin / oracle)`` of ``policy`` in ``group``."""
        for r in self.section("Against the oracle")[1:]:
            if r[0] == policy and r[1] == group:
                return r[2], r[3]
        raise CardError(f"no oracle-fraction row {policy!r} / {group!r}")

    def gap(self, policy: str, group: str) -> str:
        """``policy``'s gap closed from the table to the planner in ``group``, with its interval."""
        row = find_row(self.section("Against the planner"), policy=policy, group=group)
        if row is None:
            raise CardError(f"no gap-closed row {policy!r} / {group!r}")
        return row["gap closed"].replace("**", "")  # bold: its track's best

    def targets(self) -> tuple[str, str]:
        """The oracle-fraction targets ``(time in zone %, margin %)`` the report states."""
        m = TARGETS.search(self.text)
        if m is None:
            raise CardError(f"the {self.setting} results state no targets")
        return m["time"], m["margin"]

    def paired(self, policy: str, vs: str, group: str, metric: str) -> dict[str, str]:
        """One paired comparison: ``difference`` (with interval), ``p``, ``won_tied_lost``."""
        for r in self.section("Paired comparisons")[1:]:
            if r[:4] == [policy, vs, group, metric]:
                return {"difference": r[4], "p": r[5], "won_tied_lost": r[7]}
        raise CardError(f"no paired row {policy} vs {vs} / {group} / {metric}")


@dataclass
class Run:
    """A shipped policy folder: its run's files and its place in the benchmark."""

    folder: Path
    info: RunInfo
    stats: dict
    history: dict | None  # evaluations.npz as lists, None if the run kept none
    history_sha256: str | None
    bench: Benchmark
    label: str  # in the benchmark (ppo.s1, student.s3, ppo)
    policy: str  # the row of the summary it is part of (ppo, student)
    pooled: list[str] = field(default_factory=list)  # labels pooled into that row

    @property
    def rel(self) -> str:
        """The folder relative to the repository root (else as it is), with ``/``."""
        if self.folder.is_relative_to(PACKAGE_ROOT):
            return self.folder.relative_to(PACKAGE_ROOT).as_posix()
        return self.folder.as_posix()

    @property
    def dagger(self) -> bool:
        """Whether the policy was fitted by DAgger (``agents.learning.imitation``)."""
        return "rounds" in self.stats

    @property
    def seed(self):
        """The training seed (``args.yml``)."""
        return self.info.args.get("seed")

    @property
    def algo(self) -> str:
        """The algorithm's name in the project (``args.yml``)."""
        return str(self.info.algo)


# The shipped PPO runs trained before the finer atlas of 2026-12-15 shipped (scored by the
# coarse one in training, by the shipped one in the benchmark).
COARSE_ATLAS_RUNS = frozenset({"ppo/s1", "ppo_rig/s1", *(f"ppo/s{k}" for k in range(2, 6))})

# The shipped SB3 policies (below agents/data): the ones make run benchmarks.
# The run folders of the registry's shipped SB3 tuners of ServoTuning, below agents/data.
SHIPPED_FOLDERS = tuple(
    str(Path(run).parent.relative_to("agents/data"))
    for s in registry.TUNERS.values()
    if s.env_id == registry.TUNING and s.algo == "ppo"
    for run in s.runs
)


def shipped_folders(data: Path = DATA) -> list[Path]:
    """The folders of :data:`SHIPPED_FOLDERS`; :class:`CardError` if one has no model."""
    out = [data / name for name in SHIPPED_FOLDERS]
    missing = [str(p) for p in out if not (p / "model.zip").is_file()]
    if missing:
        raise CardError(f"no model.zip in {', '.join(missing)}")
    return out


def history_of(folder: Path) -> tuple[dict | None, str | None]:
    """The validation history and the SHA-256 of ``evaluations.npz``.

    The history is ``read_history``'s lists, with ``time_in_zone_pct``; ``(None, None)``
    if the run kept none.
    """
    path = folder / HISTORY_FILE
    if not path.is_file():
        return None, None
    try:
        hist = read_history(folder, ["time_in_zone_pct"])
    except RunError as e:  # names the file
        raise CardError(str(e)) from None
    return hist, hashlib.sha256(path.read_bytes()).hexdigest()


def train_stats(folder: Path) -> dict:
    """``folder/train_stats.json``, the run's training record; ``CardError`` naming it."""
    path = folder / "train_stats.json"
    try:
        stats = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise CardError(
            f"{path} is not a readable training record ({type(e).__name__}: {e})"
        ) from None
    if not isinstance(stats, dict):
        raise CardError(f"{path} is not a training record (a JSON object)")
    # What a card quotes: an RL run's steps and rate, or a DAgger run's rounds.
    need = (
        ("seconds", "rounds") if "rounds" in stats else ("seconds", "timesteps", "steps_per_second")
    )
    bad = [k for k in need if not isinstance(stats.get(k), list if k == "rounds" else int | float)]
    if bad:
        raise CardError(f"{path}: {', '.join(bad)} missing or not of its kind")
    return stats


def read_run_folder(folder: Path, benches: list[Benchmark]) -> Run:
    """The :class:`Run` of ``folder``, placed in the first setting whose notes name its model."""
    folder = Path(folder).resolve()
    try:  # the loader evaluate.py uses: manifest, statistics (no pickle), a whole zip
        info = check_set(model_set(folder / "model.zip"), need_replay_buffer=False).info
    except RunError as e:
        raise CardError(str(e)) from None
    stats = train_stats(folder)
    rel = (folder / "model.zip").relative_to(PACKAGE_ROOT).as_posix()
    for bench in benches:
        label = bench.models().get(rel)
        if label is None:
            continue
        policy = next((p for p, ls in bench.pooled().items() if label in ls), label)
        history, sha = history_of(folder)
        pooled = bench.pooled().get(policy, [])
        return Run(folder, info, stats, history, sha, bench, label, policy, pooled)
    raise CardError(f"{rel} is not among the benchmarked models of {SNAPSHOT}")
