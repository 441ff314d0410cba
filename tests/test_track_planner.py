"""``track-planner``: a beam search from the true state that is never below step-oracle."""

import numpy as np
import pytest

from agents.baselines.track_planner import TrackPlanner
from agents.baselines.tracking import GRID, StepOracle
from agents.common.settings import tracking_options
from agents.common.tracking_episodes import VAL_SEED0, run_tuner

SEEDS = range(VAL_SEED0, VAL_SEED0 + 3)
RIG = tracking_options("spread")


def test_a_beam_of_one_is_step_oracle_bit_for_bit():
    a = run_tuner(TrackPlanner(1, refine=(), relief_levels=0, segments=()), SEEDS, {})
    b = run_tuner(StepOracle(), SEEDS, {})
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


@pytest.fixture(scope="module")
def rig_runs():
    planner = TrackPlanner(3, refine=(0.1,), segments=((100, 0.1),), relief_levels=5)
    return planner, run_tuner(planner, SEEDS, RIG), run_tuner(StepOracle(), SEEDS, RIG)


def test_the_plan_earns_what_it_planned_with_the_rigs_sensors(rig_runs):
    # the branches draw the env's own sensor noise (cloned generators): the replayed
    # episode is the planned one, measured speed and all
    planner, rec, _ = rig_runs
    np.testing.assert_array_equal(rec["return"], planner.planned)


def test_the_plan_is_never_below_step_oracle(rig_runs):
    _, rec, oracle = rig_runs
    assert np.all(rec["return"] >= oracle["return"])
    assert rec["return"].sum() > oracle["return"].sum()  # the beam finds better paths


def test_bad_beams_are_refused():
    for beam in (0, len(GRID) + 1, 2.5):
        with pytest.raises(ValueError, match=f"beam must be an integer in \\[1, {len(GRID)}\\]"):
            TrackPlanner(beam)
    with pytest.raises(ValueError, match="refine offsets must be in \\(0, 1\\]"):
        TrackPlanner(refine=(0.1, 0.0))
    for levels in (1, -2, 2.0):
        with pytest.raises(ValueError, match="relief_levels must be 0 \\(no open line\\)"):
            TrackPlanner(relief_levels=levels)
    for segments in (((0, 0.1),), ((10, 0.0),), ((10, 1.5),), ((10,),), ((2.5, 0.1),)):
        with pytest.raises(ValueError, match="segments must be \\(steps >= 1, offset in"):
            TrackPlanner(segments=segments)
    with pytest.raises(RuntimeError, match="attach"):
        TrackPlanner()(None, np.zeros((1, 66)), {})


def test_refining_never_lowers_the_plan():
    seeds = range(VAL_SEED0 + 3, VAL_SEED0 + 5)
    coarse = TrackPlanner(2, refine=(), relief_levels=0, segments=())
    fine = TrackPlanner(2, refine=(0.1, 0.05), relief_levels=0, segments=())
    a, b = run_tuner(coarse, seeds, RIG), run_tuner(fine, seeds, RIG)
    assert np.all(b["return"] >= a["return"])
    np.testing.assert_array_equal(b["return"], fine.planned)


def test_segments_scored_to_the_horizon_never_lower_the_plan_and_replay_exactly():
    seeds = range(VAL_SEED0, VAL_SEED0 + 2)
    plain = TrackPlanner(1, refine=(), relief_levels=0, segments=())
    segmented = TrackPlanner(1, refine=(), relief_levels=0, segments=((60, 0.2),))
    a, b = run_tuner(plain, seeds, RIG), run_tuner(segmented, seeds, RIG)
    np.testing.assert_array_equal(b["return"], segmented.planned)
    assert np.all(b["return"] >= a["return"])
    assert b["return"].sum() > a["return"].sum()  # the whole-episode score finds more


def test_the_open_line_is_a_beam_of_its_own_and_the_better_plan_is_kept():
    seeds = range(VAL_SEED0, VAL_SEED0 + 2)
    grid = TrackPlanner(1, refine=(), relief_levels=0, segments=())
    both = TrackPlanner(1, refine=(), segments=())
    a, b = run_tuner(grid, seeds, RIG), run_tuner(both, seeds, RIG)
    np.testing.assert_array_equal(b["return"], both.planned)
    assert np.all(b["return"] >= a["return"])
    assert np.any(b["return"] > a["return"])  # the line wins somewhere
    # where the line's plan is kept, it holds the orifice fully open throughout
    line = b["return"] > a["return"]
    np.testing.assert_array_equal(both.plan[line, :, 0], 1.0)


def test_the_bound_check_counts_every_seeds_episodes_and_skips_the_other_plant():
    from agents.benchmark.tracking import bound_check, bound_note

    res = {
        "conventional": {"return": np.array([0.0, 0.0])},  # another plant: not bounded
        "best-fixed": {"return": np.array([-5.0, -6.0])},
        "ppo-tracking": {"return": np.array([[-1.5, -4.0], [-3.0, -1.0]])},
        "track-planner": {"return": np.array([-2.0, -2.0])},
        "step-oracle": {"return": np.array([-2.5, -2.5])},
    }
    check = bound_check(res)
    assert set(check) == {"best-fixed", "ppo-tracking"}
    assert check["ppo-tracking"] == {"episodes": 2, "of": 4, "max_by": 1.0}
    assert check["best-fixed"]["episodes"] == 0
    assert bound_note(check) == (
        "`ppo-tracking` beats `track-planner` on 2 of 4 episodes (by up to 1.00)"
    )
    del res["ppo-tracking"]
    assert bound_note(bound_check(res)).startswith("no tuner of the new circuit beats")
