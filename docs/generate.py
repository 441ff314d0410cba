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

This script holds the command line, the snapshot, the placeholders (``TABLES``,
``FUNCTIONS``) and the README's pieces; what they compute is in ``docs/docsgen/``:
``data`` (the paths, :class:`Data`, the formatting), ``benchmark`` (ServoTuning's tables),
``tracking`` (ServoTracking's) and ``speed`` (the benches').
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import re
import shutil
import sys
from pathlib import Path

# the generator's modules (docs/docsgen/) sit beside this script, which is run as a file
sys.path.insert(0, str(Path(__file__).resolve().parent))

from docsgen.benchmark import (
    _sensitivity,
    ablation_table,
    aggregate_table,
    datasets_table,
    gap_table,
    gap_value,
    headline_table,
    ident,
    oracle_fraction,
    oracle_table,
    paired_table,
    paired_value,
    retired_table,
    sensitivity_table,
    setting_headline_table,
    spread_cost_table,
    summary_table,
    wilcoxon_exact,
    x0_limit,
    x0_limit_table,
)
from docsgen.data import (
    DATA,
    DOCS,
    END,
    FIGURE_FILES,
    FIGURES,
    NESTED_FIGURES,
    PATHS_END,
    PATHS_START,
    README,
    REPORT,
    ROOT,
    SNAPSHOT,
    START,
    TEMPLATES,
    TRACKING_END,
    TRACKING_START,
    VOLATILE,
    Data,
    GenerateError,
    _dig,
    _note,
    fmt,
)
from docsgen.speed import (
    _bench_change,
    _bench_range,
    _bench_ratio,
    _bench_value,
    _when,
    jax_agreement_table,
    jax_best,
    jax_best_ratio,
    jax_combos_table,
    jax_need,
    jax_rate,
    jax_seed_range,
    jax_seeds_table,
    jax_slower,
    jax_speed_table,
    speed_against_table,
    speed_analysis_table,
    speed_atlas_pairs_table,
    speed_atlas_table,
    speed_controller_table,
    speed_cost_table,
    speed_decomp_table,
    speed_env_table,
    speed_plant_table,
    speed_spread_table,
    speed_tracking_table,
    speed_tracking_tuners_table,
)
from docsgen.tracking import (
    _track_planner,
    track_bound_table,
    tracking_bound,
    tracking_headline_table,
    tracking_pair,
    tracking_pairs_table,
    tracking_spread_cost_table,
    tracking_table,
    tracking_target_gap,
    tracking_target_win,
)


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
    "track_bound": lambda d: track_bound_table(d),
    "speed_tracking": lambda d: speed_tracking_table(d),
    "speed_tracking_tuners": lambda d: speed_tracking_tuners_table(d),
    "speed_spread": speed_spread_table,
    "jax_speed": jax_speed_table,
    "jax_seeds": jax_seeds_table,
    "jax_agreement": jax_agreement_table,
    "jax_combos": jax_combos_table,
}


def _table(d, name, *args):
    if name not in TABLES:
        raise GenerateError(f"unknown table {name!r}; known: {sorted(TABLES)}")
    return TABLES[name](d, *args)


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
    # {{ jaxseeds [KEY] }}: the range of KEY over JAX PPO's seeds (jax_ppo*.json)
    "jaxseeds": lambda d, key="jax_last_return": jax_seed_range(d, key),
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
    # {{ tmet SETTING TUNER }}: whether it beats step-model by the test
    "tmet": tracking_target_win,
    # {{ tgapmet SETTING TUNER TARGET }}: whether its gap closed reaches TARGET
    "tgapmet": tracking_target_gap,
    # {{ tbound [SETTING] }}: the tracking benchmark's check of its bound (bound.json)
    "tbound": lambda d, setting="": tracking_bound(d, setting),
    # {{ track_beam }}: track-planner's branches per episode
    "track_beam": lambda d: _track_planner().BEAM,
    # {{ track_relief_levels }}, {{ track_refine }}, {{ track_segments }}: its other stages
    "track_relief_levels": lambda d: _track_planner().RELIEF_LEVELS,
    "track_refine": lambda d: ", ".join(f"{h:g}" for h in _track_planner().REFINE),
    "track_segments": lambda d: "; ".join(
        f"L = {n}, h = {h:g}" for n, h in _track_planner().SEGMENTS
    ),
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
