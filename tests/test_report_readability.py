"""The benchmark's report reads without the code: named inputs, defined metrics, honest axes."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from agents.benchmark import figures
from agents.benchmark.notes import context
from agents.benchmark.report import DEFINITIONS
from agents.common import scenario_sets
from agents.common.metrics import HEADS


def test_results_md_names_the_scenario_set_and_the_atlas():
    scen, groups = scenario_sets.load("test")
    scen_line, atlas_line = context("test", 200, {}, scen, groups)
    assert "`scenarios_test.json` (48 episodes: 24 nominal, 24 drift" in scen_line
    assert "`atlas.npz` (the shipped one)" in atlas_line
    assert "the thesis's model" in atlas_line
    floored = context("test", 200, {"cavitation": True}, scen, groups)
    assert "`atlas_cavitation.npz`" in floored[1]
    assert "vacuum-floored" in floored[1]


def test_every_column_of_the_summary_is_defined():
    for head in HEADS.values():
        assert f"**{head}**" in DEFINITIONS, head
    assert "action units" in DEFINITIONS


def test_one_legend_entry_per_policy_however_many_seeds():
    fig, ax = plt.subplots()
    for lab in ("zone-oracle", "ppo.s1", "ppo.s2", "ppo.s3", "student.s1"):
        ax.plot([0, 1], [0, 1], label=lab)
    _, labels = figures.unique_labels(ax)
    assert labels == ["zone-oracle", "ppo", "student"]
    plt.close(fig)


def test_the_margin_axis_is_set_by_the_tuners_not_by_fixed():
    pooled = {
        "fixed": {"zone_margin_db": np.array([[-3.0, -2.5, 0.1]])},
        "zone-oracle": {"zone_margin_db": np.array([[0.1, 0.2, 0.4]])},
        "ppo": {"zone_margin_db": np.array([[0.0, 0.15, 0.3], [0.05, 0.1, 0.2]])},
    }
    lo, hi = figures._margin_limits(pooled, list(pooled))
    # ppo's episodes are its runs' means: 0.025 ... 0.25; the oracle's reach 0.4
    assert lo == np.float64(0.025 - 0.05 * 0.375)
    assert hi == np.float64(0.4 + 0.05 * 0.375)


def test_a_held_tuning_is_a_line_not_a_histogram_spike(tmp_path, monkeypatch):
    binned, lines = [], []
    hist, axvline = matplotlib.axes.Axes.hist, matplotlib.axes.Axes.axvline

    def spy_hist(self, *a, **kw):
        binned.append(kw.get("label"))
        return hist(self, *a, **kw)

    def spy_line(self, *a, **kw):
        lines.append(kw.get("label"))
        return axvline(self, *a, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "hist", spy_hist)
    monkeypatch.setattr(matplotlib.axes.Axes, "axvline", spy_line)
    rng = np.random.default_rng(0)
    recs = {
        "fixed": {"x0": np.full((2, 50), 0.379), "p_r": np.full((2, 50), 0.1)},
        "zone-oracle": {"x0": rng.uniform(0.2, 1.4, (2, 50)), "p_r": rng.uniform(0, 0.3, (2, 50))},
    }
    figures.plot_tunings(recs, tmp_path / "t.png")
    assert binned == ["zone-oracle"]
    assert "fixed (held)" in lines
    assert (tmp_path / "t.png").stat().st_size > 5000
