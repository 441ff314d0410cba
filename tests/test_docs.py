"""The docs and the README: generated tables match the committed snapshot, links and
commands are sound.

The benchmark tables of ``README.md`` and ``docs/*.md`` are made by ``docs/generate.py``
from the snapshot ``docs/data/`` of ``make run``'s ``report/``; these tests fail when a
generated file was edited by hand or not regenerated (``make docs`` fixes that).
"""

from __future__ import annotations

import csv
import importlib.util
import itertools
import json
import re
import shlex
import shutil
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
README = ROOT / "README.md"


def _load_generator():
    spec = importlib.util.spec_from_file_location("docs_generate", DOCS / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


gen = _load_generator()
from docsgen.data import HEADS, METRICS  # noqa: E402  (on the path the generator set)


def _summary(name="results.csv"):
    with (DOCS / "data" / name).open(newline="", encoding="utf-8") as f:
        return {(r["policy"], r["group"]): r for r in csv.DictReader(f)}


def _table_rows(text: str) -> list[list[str]]:
    rows = []
    for line in text.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= set("-:") for c in cells):
                rows.append(cells)
    return rows


def _mean_ci(cell: str) -> tuple[float, float]:
    mean, ci = cell.split("±")
    return float(mean), float(ci)


def test_snapshot_is_committed_data():
    for name in gen.SNAPSHOT.values():
        assert (DOCS / "data" / name).is_file(), f"docs/data/{name} missing: run make docs"


def test_generated_files_are_up_to_date():
    stale = gen.stale()
    assert not stale, (
        "generated files differ from docs/generate.py's output (run make "
        "docs):\n" + "\n".join(stale.values())
    )


def test_jax_agreement_run_is_within_the_tests_tolerances():
    """The committed runs behind docs/jax.md's agreement tables (tests/jax_twin_helpers.py
    --json) pass tests/test_jax_twin.py's own bounds, and their parts add up."""
    a = json.loads((ROOT / "bench/results/jax_agreement.json").read_text(encoding="utf-8"))
    assert a["config"]["dtype"] == "float64"
    assert a["failed"] == 0
    assert a["episodes"] == 4 * a["config"]["scenarios"]  # two settings, two policies
    assert a["steps"] == a["episodes"] * a["config"]["steps"]
    assert a["reward"] <= 1e-6
    assert a["episode_reward"] <= 1e-4
    assert a["margin"] <= 0.003
    assert a["obs_within_1e-6"] >= 0.99
    assert a["obs"] <= 1e-3
    combos = a["combos"].values()
    assert sum(c["steps_beyond_1e-6"] for c in combos) == a["steps_beyond_1e-6"]
    assert max(c["obs"] for c in combos) == a["obs"]
    assert a["obs_within_1e-6"] == pytest.approx(1 - a["steps_beyond_1e-6"] / a["steps"])
    f32 = json.loads(
        (ROOT / "bench/results/jax_agreement_float32.json").read_text(encoding="utf-8")
    )
    assert f32["config"]["dtype"] == "float32"
    assert f32["failed"] == 0
    assert a["obs"] < f32["obs"] < 1e-2  # float32's rounding, above float64's


def test_jax_speed_ratios_are_the_rows():
    """The page's "N-M times slower" is the range of the table's numba / JAX column."""
    d = gen.Data()
    rows = _table_rows(gen.jax_speed_table(d))[1:]
    for cores in {r[0] for r in rows}:
        ratios = [float(r[-1]) for r in rows if r[0] == cores]
        lo, hi = gen.jax_slower(d, cores).partition("-")[::2]
        # both have one decimal
        assert min(ratios) == float(lo)
        assert max(ratios) == float(hi or lo)


def test_readme_table_is_the_snapshot():
    """One row per tuner of either setting, by track: what it uses, its runs, both settings'
    figures, and each track's best gap closed in bold."""
    from agents.common import registry

    text = README.read_text(encoding="utf-8")
    block = text.split(gen.START, 1)[1].split(gen.END, 1)[0]
    rows = _table_rows(block)
    body = rows[1:]
    ideal, real = _summary(), _summary("realistic_results.csv")
    names = [p for (p, g) in ideal if g == "all"]
    names += [p for (p, g) in real if g == "all" and p not in names]
    order = {u: i for i, u in enumerate(registry.USES)}
    names.sort(key=lambda p: order[registry.spec(p).uses])  # stable: the table's order within
    assert [r[0].removesuffix(" (reference)") for r in body] == names
    for col in (5, 8):  # the gap closed of each setting: the track's largest in bold
        for use in registry.USES[:3]:  # the future's is the bound itself
            cells = [r[col] for r in body if r[1] == use and r[col]]
            bold = [float(c.strip("*")) for c in cells if c.startswith("**")]
            assert len(bold) == 1, (use, cells)
            assert bold[0] >= max(float(c.strip("*")) for c in cells), (use, cells)
    for r in body:
        name = r[0].removesuffix(" (reference)")
        spec = registry.spec(name)
        assert r[1] == spec.uses
        assert int(r[2]) == (len(spec.runs) if spec.learned else 1)
        for summary, (reward, zone) in ((ideal, r[3:5]), (real, r[6:8])):
            row = summary.get((name, "all"))
            if row is None:
                assert reward == zone == "", (name, r)
                continue
            mean, ci = _mean_ci(reward)
            assert mean == pytest.approx(float(row["episode_reward"]), abs=0.051), name
            assert ci == pytest.approx(float(row["episode_reward_ci95"]), abs=0.051), name
            assert float(zone) == pytest.approx(float(row["time_in_zone_pct"]), abs=0.051), name


def test_benchmark_page_tables_are_the_snapshot():
    text = (DOCS / "benchmark.md").read_text(encoding="utf-8")
    summary = _summary()
    seen = set()
    for section in re.split(r"^### ", text, flags=re.M)[1:]:
        title = section.splitlines()[0]
        group = (
            "all"
            if title.startswith("All")
            else "nominal"
            if "45 degC" in title
            else "drift"
            if "drifting" in title
            else None
        )
        if group is None:
            continue
        rows = _table_rows(section.split("\n## ")[0])
        header = rows[0]
        for r in rows[1:]:
            row = summary[(r[0].removesuffix(" (reference)"), group)]
            assert f"({row['episodes']} episodes)" in title or f"All {row['episodes']}" in title
            for head, metric in zip(HEADS, METRICS, strict=True):
                mean, ci = _mean_ci(r[header.index(head)])
                assert mean == pytest.approx(float(row[metric]), abs=0.0051), (r[0], metric)
                assert ci == pytest.approx(float(row[metric + "_ci95"]), abs=0.0051)
            seen.add((row["policy"], group))
    assert seen == set(summary), "docs/benchmark.md does not list every policy and group"


def test_tables_follow_the_data(tmp_path):
    """Change the snapshot and the generated tables change with it: nothing is typed."""
    data = tmp_path / "data"
    shutil.copytree(DOCS / "data", data)
    path = data / "results.csv"
    rows = list(csv.DictReader(path.open(newline="", encoding="utf-8")))
    for r in rows:
        if r["policy"] == "ppo" and r["group"] == "all":
            r["time_in_zone_pct"] = "12.3456"
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    d = gen.Data(data=data)
    # after the ideal episode reward's column
    assert re.search(r"\| ppo \| observations \| 5 \| [^|]+ \| 12\.3 \|", gen.headline_table(d))
    findings = gen.render((DOCS / "templates" / "findings.md").read_text(encoding="utf-8"), d)
    assert "PPO is in the zone 12.3 % of the" in findings


def test_tables_are_well_formed():
    """Each Markdown table's rows have its header's number of cells (else no table)."""
    pages = [README, *sorted(DOCS.glob("*.md")), *sorted((DOCS / "api").glob("*.md"))]
    for page in pages:
        width = None
        for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            stripped = line.strip()
            if not stripped.startswith("|"):
                width = None
                continue
            cells = len(stripped.strip("|").split("|"))
            if width is None:
                width = cells
            assert cells == width, f"{page.name}:{n}: {cells} cells, the header has {width}"


def test_every_placeholder_is_filled():
    for path, text in gen.outputs().items():
        assert "{{" not in text, path
        assert "}}" not in text, path


def test_readme_is_a_front_page():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200


LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize(
    "page",
    [README, *sorted(DOCS.glob("*.md")), *sorted((DOCS / "api").glob("*.md"))],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_relative_links_resolve(page):
    for target in LINK.findall(page.read_text(encoding="utf-8")):
        if "://" in target:
            continue
        assert (page.parent / target).exists(), f"{page.name}: broken link {target}"


def _code_blocks() -> list[tuple[str, str]]:
    """Every shell command of the README and the docs, as ``(page, command)``."""
    out = []
    for page in [README, *sorted(DOCS.glob("*.md")), *sorted((DOCS / "templates").glob("*.md"))]:
        for block in re.findall(r"```bash\n(.*?)```", page.read_text(encoding="utf-8"), re.S):
            for cmd in block.replace("\\\n", " ").splitlines():
                cmd = cmd.split("  #")[0].strip()
                if cmd:
                    out.append((page.name, cmd))
    return out


# Where a documented command may write: ignored or outside the working tree.
ALLOWED_OUT = ("/tmp/", "report", "runs/")
OUT_FLAGS = {"--out", "--png", "--json", "--plot", "--md", "-f", "--log-folder", "-w"}


def test_commands_write_only_to_ignored_paths():
    for page, cmd in _code_blocks():
        for part in cmd.split("&&"):
            words = shlex.split(part)
            for flag, value in itertools.pairwise(words):
                if flag in OUT_FLAGS and not (
                    flag == "--out"
                    and value.endswith(".npz")
                    and value.startswith("servo_env/data/")
                ):
                    assert value.startswith(ALLOWED_OUT), f"{page}: {cmd!r} writes {value}"


def test_known_command_pitfalls():
    cmds = [c for _, c in _code_blocks()]
    zoo = [c for c in cmds if "rl_zoo3.train" in c]
    assert zoo
    assert all("--num-threads 1" in c and " -f " in c for c in zoo)
    installs = [c for c in cmds if re.search(r"pip install .*(\.whl|-e \")", c)]
    assert installs
    assert all("-c constraints-cpu.txt" in c for c in installs)
    assert not [
        c for c in cmds if re.search(r"servo_env\.(analysis|atlas)\.\w+ ", c) and " -m " in c
    ], "run the command-line tools as servo_env.cli.*"


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        base = ROOT.joinpath(*parts[:k])
        for module in (base.with_suffix(".py"), base / "__init__.py"):
            if module.is_file():
                rest = parts[k:]
                if not rest:
                    return True
                src = module.read_text(encoding="utf-8")
                return (
                    len(rest) == 1
                    and re.search(rf"^(class|def) {rest[0]}\b|^{rest[0]}\s*[:=]", src, re.M)
                    is not None
                )
    return False


def test_api_reference_targets_exist():
    targets = []
    for page in sorted((DOCS / "api").glob("*.md")):
        targets += re.findall(r"^::: (\S+)", page.read_text(encoding="utf-8"), re.M)
    assert targets
    missing = [t for t in targets if not _resolves(t)]
    assert not missing, f"API reference names what does not exist: {missing}"


@pytest.mark.slow
def test_the_pictures_are_what_the_code_draws(tmp_path, monkeypatch):
    """``docs/pictures.py``'s figures, drawn again, are the committed ones (``make figures``).

    The episode is the env's own ``render()`` of a zone-oracle episode; Agg draws the same
    pixels from the same inputs, so a stale picture differs by far more than the 1/255
    mean allowed for another machine's font hinting.
    """
    import matplotlib.pyplot as plt

    monkeypatch.syspath_prepend(str(DOCS))
    import pictures

    monkeypatch.setattr(pictures, "FIGURES", tmp_path)
    assert pictures.main() == 0
    for name in ("circuit.png", "episode.png"):
        new, kept = plt.imread(tmp_path / name), plt.imread(DOCS / "figures" / name)
        assert new.shape == kept.shape, name
        assert np.abs(new[..., :3] - kept[..., :3]).mean() < 1 / 255, name
    for page in (DOCS / "index.md", DOCS / "env.md"):
        head = page.read_text(encoding="utf-8").split("\n## ", 1)[0]
        assert "figures/episode.png" in head, page


def test_the_home_tables_fit_the_page():
    """At most six columns a table on the home page: the width that Material's content
    column shows whole at 1280 px (seen in headless Chromium; nine were cut off)."""
    text = (DOCS / "index.md").read_text(encoding="utf-8")
    rows = _table_rows("\n".join(line.strip() for line in text.splitlines()))  # tabs indent
    assert len(rows) > 20
    assert max(len(r) for r in rows) <= 6
