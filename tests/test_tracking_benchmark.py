"""The tracking benchmark: paired episodes, the report's files, the baselines' tunings."""

import csv

import numpy as np

from agents.baselines.tracking import NOMINAL, HeldTuning, SettlingMapOracle
from agents.benchmark import tracking


def test_same_episodes_for_every_tuner_and_a_starved_orifice_loses():
    good = tracking.run(HeldTuning(*NOMINAL), 4, {})
    again = tracking.run(HeldTuning(*NOMINAL), 4, {})
    np.testing.assert_array_equal(good["return"], again["return"])
    starved = tracking.run(HeldTuning(0.05, 0.1), 4, {})
    # Paired: the same four references, and throttling the return line hurts on each.
    assert np.all(starved["return"] < good["return"])
    np.testing.assert_allclose(good["error"], good["error_true"])  # ideal sensors


def test_map_oracle_reads_the_true_load():
    o = SettlingMapOracle(1.0, t_l_values=(0.058, 0.232))
    from servo_env.envs.tracking.envs import ServoTrackingEnv

    iface = ServoTrackingEnv().interface
    info = {"condition": {"t_l": np.array([0.05, 0.2])}}
    a = o(iface, np.zeros((2, 3)), info)
    np.testing.assert_allclose(a, iface.actions.action(*o.tunings.T), rtol=1e-6)


def test_report_files(tmp_path):
    assert tracking.main(["--out", str(tmp_path), "--episodes", "3"]) == 0
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    assert len(rows) == 3 * 4
    assert {r["tuner"] for r in rows} == {
        "conventional",
        "fixed",
        "settling-table",
        "settling-map-oracle",
    }
    md = (tmp_path / "results.md").read_text()
    assert "Wilcoxon" in md
    assert (tmp_path / "returns.png").stat().st_size > 5000
