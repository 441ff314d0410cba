"""The restarting identifier (zone-mpc's): quiet when nothing jumps, quick when it does."""

import re

import numpy as np
import pytest
from benchmark_helpers import load_jump

from agents.baselines.controllers import ZoneAdaptiveController
from agents.baselines.identification import RestartingIdentifier
from agents.benchmark import jumps
from agents.benchmark.rollout import EVAL_SEED, make_eval_env, run_policy
from servo_env.envs.interface import ObservationLayout
from servo_env.scenarios.scenario import Scenario


def run(scen, restart, horizon=200, input_fit=False, **kw):
    venv = make_eval_env(scen, horizon, kw)
    pol = ZoneAdaptiveController(venv, restart=restart, input_fit=input_fit)
    return run_policy(pol, venv, horizon), pol


def test_a_steady_condition_never_restarts_and_estimates_as_the_window():
    scen = [Scenario.constant(t_l=t, w=w) for t in (0.03, 0.12) for w in (0.3, 0.9)]
    base, _ = run(scen, False, 60)
    cd, pol = run(scen, True, 60)
    assert pol._ident.jumps.sum() == 0
    for q in ("v_off", "v_amp", "t_l", "temperature"):
        np.testing.assert_array_equal(cd[f"est_{q}"], base[f"est_{q}"])
    np.testing.assert_array_equal(cd["reward"], base["reward"])


@pytest.mark.parametrize("kw", [{}, {"sensors": "rig"}])
def test_after_a_load_jump_it_reconverges_in_one_step(kw):
    scen = [load_jump(), load_jump((0.16, 0.04), 11.0)]
    base, _ = run(scen, False, **kw)
    cd, pol = run(scen, True, **kw)
    assert (pol._ident.jumps >= 1).all()
    lag = jumps.after_jumps(base, "t_l")
    lag_cd = jumps.after_jumps(cd, "t_l")
    # the jump's own step is the same for both (each acts on the old load) ...
    assert lag_cd[0] == pytest.approx(lag[0], rel=0.05)
    # ... then the window blends both loads for three more steps; the restart does not
    assert lag[1:4].min() > 0.04
    assert lag_cd[1:4].max() < 0.02
    assert (
        np.median(jumps.steps_to_reconverge(cd)) <= 1 < np.median(jumps.steps_to_reconverge(base))
    )


def test_jump_analysis_on_a_record_made_by_hand():
    t_l = np.array([[0.1] * 5 + [0.2] * 5])
    est = np.array([[0.1] * 6 + [0.15, 0.19, 0.2, 0.2]])
    rec = {"t_l": t_l, "v_off": np.zeros((1, 10)), "v_amp": np.zeros((1, 10)), "est_t_l": est}
    assert jumps.jump_mask(rec).sum() == 1
    np.testing.assert_allclose(jumps.after_jumps(rec, "t_l", 4), [0.1, 0.05, 0.01, 0.0])
    np.testing.assert_array_equal(jumps.steps_to_reconverge(rec), [2])


@pytest.mark.parametrize("name", ["tl_threshold", "cmd_threshold"])
@pytest.mark.parametrize("bad", [0, -1.0, "0.1", None])
def test_a_bad_threshold_is_refused_by_name(name, bad):
    with pytest.raises(ValueError, match=f"{name} must be a number > 0"):
        RestartingIdentifier(2, ObservationLayout(16), 13.87, **{name: bad})


def test_evaluate_knows_it_and_reports_the_recovery(tmp_path):
    from agents.benchmark import evaluate

    assert EVAL_SEED == 2026
    out = tmp_path / "r"
    evaluate.main(["--policies", "zone-adaptive,zone-mpc", "--out", str(out),
                   "--horizon", "40"])  # fmt: skip
    text = (out / "results.md").read_text()
    assert "zone-mpc after the " in text
    assert "| zone-mpc | zone-adaptive | all | episode_reward |" in text


def test_a_run_without_jumps_notes_no_recovery_and_no_nan(tmp_path):
    from agents.benchmark import evaluate

    out = tmp_path / "r"
    evaluate.main(["--policies", "zone-mpc", "--out", str(out), "--horizon", "2"])
    text = (out / "results.md").read_text()
    assert "after the" not in text
    assert not re.search(r"\bnan\b", text, re.IGNORECASE)
