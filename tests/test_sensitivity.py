"""servo_env.analysis.sensitivity: the zone's shift and the nominal choice's regret."""

from __future__ import annotations

import numpy as np
import pytest

from servo_env.analysis import sensitivity as sens
from servo_env.cli import sensitivity as cli
from servo_env.model.params import PlantParams

COND = sens.CONDITIONS[:1]  # 0.12 + 0.048 sin, 45 degC
X0 = np.geomspace(0.1, 1.5, 4)
PR = (0.0, 0.2)


@pytest.fixture(scope="module")
def nominal():
    return sens.margins(None, 0.0, COND, X0, PR)


def test_no_change_no_shift_and_no_regret(nominal):
    for q in ("alpha", "x0_calibration"):
        s = sens.sensitivity(q, 0.0, COND, X0, PR, nominal)
        assert (s.shift == 0).all()
        assert (s.regret == 0).all()
        np.testing.assert_array_equal(s.best_true, s.best_nominal)


def test_a_calibration_is_the_plant_at_the_scaled_set_point(nominal):
    """The orifice opening 20 % wider than its dial is the nominal plant at 1.2 x0."""
    got = sens.margins("x0_calibration", 0.2, COND, X0, PR)
    np.testing.assert_array_equal(got, sens.margins(None, 0.0, COND, 1.2 * X0, PR))
    field = sens.margins("alpha", 0.2, COND, X0, PR)
    np.testing.assert_array_equal(
        field, sens.margins(None, 0.0, COND, X0, PR, params=PlantParams(alpha=8.30 * 1.2))
    )


def test_regret_is_the_true_margin_lost_and_the_orifice_matters_most(nominal):
    rows = {q: sens.sensitivity(q, 0.2, COND, X0, PR, nominal) for q in ("x0_calibration", "c_em")}
    for s in rows.values():
        assert (s.regret >= 0).all()
    # the metering orifice sets the return flow; the external leakage is 1/20 of the
    # leakage (c_em = 0.0039 of 0.08): a wrong opening misreports the margin far more
    assert rows["x0_calibration"].shift.mean() > 10 * rows["c_em"].shift.mean()


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"parameter": "beta"}, "parameter must be one of alpha, gamma"),
        ({"parameter": "alpha", "d": -1.0}, "d must be"),
        ({"conditions": [(0.15, 0.1, 0.058)]}, "conditions must be rows"),
    ],
)
def test_bad_input_is_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        sens.margins(**{"conditions": COND, "x0": X0, "p_r": PR, **kw})


@pytest.mark.parametrize("d", ["0", "-0.1", "1", "nan"])
def test_the_cli_refuses_a_change_outside_its_range(d, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--d", d])
    assert e.value.code == 2
    assert "--d must be in (0, 0.9]" in capsys.readouterr().err
