"""The step-trend table: its verdict rule, and the claims the model reproduces."""

import numpy as np
import pytest

from servo_env.analysis import trends
from servo_env.analysis.trends import step_trends, trends_markdown


def test_verdict_rule():
    k = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    assert trends._judge(k, k**2, +1)[0] == "agrees"
    assert trends._judge(k, -k, +1)[0] == "disagrees"
    assert trends._judge(k, np.array([1, 3, 2, 5, 1.0]), +1)[0] == "no clear trend"
    assert trends._judge(k, 1 + 0.01 * k, None)[0] == "agrees"
    assert trends._judge(k, 1 + k, None)[0] == "disagrees"
    assert trends._judge(k, np.full(5, np.nan), None)[0].startswith("undefined")


@pytest.fixture(scope="module")
def table():
    return step_trends()


def verdict(table, loop, knob, claim):
    (row,) = [
        r for r in table["rows"] if r["loop"] == loop and r["knob"] == knob and r["claim"] == claim
    ]
    return row


@pytest.mark.parametrize("loop", ["open loop", "eps 1"])
def test_claims_the_model_reproduces(table, loop):
    # Steady speed falls with a smaller orifice and a higher back pressure (the flow
    # drop across x0 and the back pressure's torque), and back pressure damps.
    for knob in ("x0", "p_r"):
        assert verdict(table, loop, knob, "lower steady-state velocity")["verdict"] == "agrees"
    assert verdict(table, loop, "p_r", "less overshoot")["verdict"] == "agrees"
    ratio = verdict(
        table, loop, "config", "damped natural frequency about 1/sqrt2 of the conventional's"
    )
    assert 0.7 < ratio["value"] < 0.82


def test_table_has_every_claim_per_loop_and_renders(table):
    assert len(table["rows"]) == 2 * (len(trends.CLAIMS) + 3)
    md = trends_markdown(table)
    assert md.count("\n| open loop |") == len(trends.CLAIMS) + 3
    assert "rho" in md
