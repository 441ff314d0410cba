"""The tracking benchmark: paired episodes, the report's files, the baselines' tunings."""

import csv
import json

import numpy as np
import pytest

from agents.baselines.identification import ConditionIdentifier
from agents.baselines.tracking import (
    GRID,
    NOMINAL,
    HeldTuning,
    StepOracle,
    best_fixed,
    grid_returns,
)
from agents.benchmark import tracking
from agents.common.tracking_episodes import VAL_SEED0, run_tuner


def test_same_episodes_for_every_tuner_and_a_starved_orifice_loses():
    good = tracking.run(HeldTuning(*NOMINAL), 4, {})
    again = tracking.run(HeldTuning(*NOMINAL), 4, {})
    np.testing.assert_array_equal(good["return"], again["return"])
    starved = tracking.run(HeldTuning(0.05, 0.1), 4, {})
    # Paired: the same four references, and throttling the return line hurts on each.
    assert np.all(starved["return"] < good["return"])
    np.testing.assert_allclose(good["error"], good["error_true"])  # ideal sensors


def test_grid_batch_equals_each_tuning_run_alone():
    seeds = [VAL_SEED0, VAL_SEED0 + 1]
    grid = (GRID[0], GRID[-1], (0.379, 0.1))
    ret = grid_returns(seeds, {}, grid)
    for c, (x0, p_r) in enumerate(grid):
        alone = run_tuner(HeldTuning(x0, p_r), seeds, {})["return"]
        np.testing.assert_allclose(ret[c], alone, rtol=1e-12)


def test_best_fixed_is_the_grid_cell_best_on_validation_and_beats_five_turns():
    tuned = best_fixed({}, episodes=4)
    assert (tuned.x0, tuned.p_r) in GRID
    seeds = range(VAL_SEED0, VAL_SEED0 + 4)
    mine = run_tuner(tuned, seeds, {})["return"].mean()
    five_turns = run_tuner(HeldTuning(*NOMINAL), seeds, {})["return"].mean()
    # The thesis's 5 turns at 100 psi throttle the return line: on the task's own
    # episodes a wider orifice at low back pressure tracks closer (measured: -582
    # against -755 over 16 validation episodes).
    assert mine > five_turns + 20.0


@pytest.mark.parametrize("sensors", ["ideal", "rig"])
def test_identification_finds_the_load_in_the_closed_loop(sensors):
    from servo_env.envs.tracking.envs import ServoTrackingVectorEnv

    kw = {} if sensors == "ideal" else {"sensors": "rig"}
    n = 8
    env = ServoTrackingVectorEnv(n, max_episode_steps=200, autoreset_mode="Disabled", **kw)
    iface = env.interface
    ident = ConditionIdentifier(n, iface.observations, iface.dt_star, 4)
    held = HeldTuning(*NOMINAL)
    obs, info = env.reset(seed=list(range(VAL_SEED0, VAL_SEED0 + n)))
    errs = []
    for k in range(60):
        est = ident.update(obs)
        if k >= 4:  # the window holds 4 intervals of the episode
            errs.append(est["t_l"] - np.asarray(info["condition"]["t_l"]))
        obs, _, _, _, info = env.step(held(iface, obs, info))
    # The torque balance needs no spool model, so the loop's current does not enter:
    # median error 0.003 (ideal) and 0.005 (rig) of a load range 0-0.23, measured on 16
    # episodes; larger errors are the windows that straddle a load jump.
    assert np.median(np.abs(errs)) < 0.01


def test_report_files(tmp_path):
    assert tracking.main(["--out", str(tmp_path), "--episodes", "3", "--learned", ""]) == 0
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    names = {
        "conventional",
        "fixed",
        "best-fixed",
        "settling-table",
        "step-model",
        "step-oracle",
        "track-planner",
        "held-hindsight",
    }
    assert len(rows) == 3 * len(names)
    assert {r["tuner"] for r in rows} == names
    ret = {(r["tuner"], r["episode"]): float(r["return"]) for r in rows}
    for i in "012":  # hindsight holds, per episode, the grid's best: best-fixed is a cell
        assert ret["held-hindsight", i] >= ret["best-fixed", i]
        assert ret["track-planner", i] >= ret["step-oracle", i]  # its branch 0 is the oracle
    res = {r["tuner"]: r for r in csv.DictReader((tmp_path / "results.csv").open())}
    assert float(res["best-fixed"]["gap_closed"]) == pytest.approx(0.0, abs=1e-12)
    assert float(res["track-planner"]["gap_closed"]) == pytest.approx(1.0)
    assert float(res["step-oracle"]["gap_closed"]) <= 1.0
    assert list(res)[-3:] == ["step-oracle", "track-planner", "held-hindsight"]
    assert json.loads((tmp_path / "bound.json").read_text())["step-model"]["of"] == 3
    md = (tmp_path / "results.md").read_text()
    assert "Wilcoxon" in md
    assert "gap closed" in md
    assert (tmp_path / "returns.png").stat().st_size > 5000


def test_learned_argument_is_checked(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        tracking.main(["--out", str(tmp_path), "--learned", "ppo=/no/such/model.zip"])
    assert e.value.code == 2
    assert "--learned" in capsys.readouterr().err


class _Peeking(HeldTuning):
    """A held tuning that previews every grid tuning before each step, then holds."""

    def attach(self, core):
        self.core = core

    def __call__(self, interface, obs, info):
        for c in GRID[::7]:
            self.core.preview(np.broadcast_to(interface.actions.action(*c), (len(obs), 2)))
        return super().__call__(interface, obs, info)


@pytest.mark.parametrize("sensors", ["ideal", "rig"])
def test_preview_leaves_the_episode_untouched(sensors):
    kw = {} if sensors == "ideal" else {"sensors": "rig"}
    seeds = [VAL_SEED0, VAL_SEED0 + 1]
    plain = run_tuner(HeldTuning(0.6, 0.1), seeds, kw)
    peeked = run_tuner(_Peeking(0.6, 0.1), seeds, kw)
    # the rig's noise generators included: a preview draws no reading
    for k in plain:
        np.testing.assert_array_equal(plain[k], peeked[k])


def test_step_oracle_of_one_tuning_is_that_tuning_and_the_grid_beats_best_fixed():
    seeds = range(VAL_SEED0, VAL_SEED0 + 4)
    held = run_tuner(HeldTuning(0.6, 0.1), seeds, {})["return"]
    np.testing.assert_array_equal(run_tuner(StepOracle([(0.6, 0.1)]), seeds, {})["return"], held)
    # Measured on the 48 test episodes: -388 against best-fixed's -489; a step ahead
    # is worth it on every one of these four.
    oracle = run_tuner(StepOracle(), seeds, {})["return"]
    best = run_tuner(best_fixed({}, episodes=4), seeds, {})["return"]
    assert np.all(oracle > best)
