"""The settling-time optimiser: feasible, no worse than its grid, and its map."""

import numpy as np
import pytest

from servo_env.analysis import settling
from servo_env.model.params import PlantParams


@pytest.fixture(scope="module")
def nominal():
    return settling.optimise(n_x0=10, n_pr=7, starts=2)


def test_optimum_meets_both_constraints_and_beats_every_feasible_grid_point(nominal):
    o, c = nominal["optimum"], nominal["conventional"]
    assert o["gain"] >= c["gain"]
    assert o["overshoot"] <= nominal["overshoot_max"]
    gx, gp = nominal["grid"]["x0"], nominal["grid"]["p_r"]
    X, R = np.meshgrid(gx, gp, indexing="ij")
    g = settling.evaluate(PlantParams(), 1.0, "new", X, R, 0.05, 0.25)
    feas = np.array(nominal["grid"]["feasible"])
    assert feas.any()
    assert o["t_s"] <= g["t_s"][feas].min() + 1e-12
    # Re-evaluated at the reported tuning, the reported figures come back.
    again = settling.evaluate(PlantParams(), 1.0, "new", o["x0"], o["p_r"], 0.05, 0.25)
    assert float(again["t_s"]) == pytest.approx(o["t_s"])


def test_lower_damped_frequency_at_the_optimum(nominal):
    # Chapter 8's premise, at the optimum: the new loop rings slower.
    assert nominal["optimum"]["w_d"] < nominal["conventional"]["w_d"]


def test_no_feasible_tuning_is_reported_as_none():
    out = settling.optimise(overshoot_max=0.0, n_x0=6, n_pr=4, starts=1)
    assert out["optimum"] is None
    with pytest.raises(ValueError, match="overshoot_max"):
        settling.optimise(overshoot_max=-1.0)
    with pytest.raises(ValueError, match="v_to"):
        settling.optimise(v_from=0.3, v_to=0.2)


def test_map_cells_are_consistent():
    m = settling.settling_map(t_l_values=(0.058,), p_r_values=(0.1, 0.5), n_x0=10)
    a, b = m["cells"]
    assert a["ratio"] == pytest.approx(a["t_s"] / a["conventional_t_s"])
    # At p_r 0.5 the back pressure eats the gain: no tuning reaches the conventional's.
    assert b["x0"] is None
    assert b["ratio"] is None
