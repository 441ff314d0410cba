"""Bounded work and numpy scalars in the closed-loop CLIs, the analyses and the env (issue 32).

Reproductions: ``servo-step --eps 1 --square 1e-9`` and ``servo-bode --w 1e-6:1:3`` ran
for minutes (a dwell or a square wave simulates whole periods, ``2 pi / w*`` each), and
``--square 1e-6`` ended in an ``IntegrationError`` (exit code 1); ``ModelOptions(eps=
np.float32(1.0))`` was refused as if 1.0 were not a number.  One minimum,
``model.signals.W_MIN``, now holds for the CLIs, the analyses and the env's scenarios.
Every case is refused before any simulation (milliseconds each).
"""

from __future__ import annotations

import numpy as np
import pytest

from servo_env.analysis.cycle import drive
from servo_env.analysis.step import square_response
from servo_env.cli import bode, step
from servo_env.model.options import ModelOptions
from servo_env.model.packing import pack_params
from servo_env.model.signals import W_MAX, W_MIN
from servo_env.scenarios.generators import RandomScenarios


def _usage_error(main, argv, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("w", ["1e-9", "1e-6", "0.00099", "0", "-1", "11"])
def test_servo_step_refuses_a_square_wave_outside_the_w_range(w, capsys):
    err = _usage_error(step.main, ["--eps", "1", "--square", w], capsys)
    assert f"--square must be a w* in [{W_MIN:g}, {W_MAX:g}]" in err


@pytest.mark.parametrize("spec", ["1e-6:1:3", "0.0009:1:3", "0:1:3"])
def test_servo_bode_refuses_frequencies_below_the_minimum(spec, capsys):
    err = _usage_error(bode.main, ["--w", spec], capsys)
    assert f"--w needs {W_MIN:g} <= START < STOP <= {W_MAX:g}" in err


def test_the_minimum_itself_is_accepted():
    np.testing.assert_allclose(bode.parse_w(f"{W_MIN}:1:4"), [1e-3, 1e-2, 1e-1, 1.0])
    assert RandomScenarios(w=W_MIN).w == (W_MIN, W_MIN)


def test_the_analyses_and_the_env_share_the_minimum():
    prm = pack_params(1)
    with pytest.raises(ValueError, match=r"w \(w\*\) must be in \[0.001, 10\]"):
        drive(1, 1e-6, 0.15, 0.1)
    with pytest.raises(ValueError, match=r"w \(w\*\) must be in \[0.001, 10\]"):
        square_response(prm, w=1e-6)
    with pytest.raises(ValueError, match=r"within \[0.001, 10\]"):
        RandomScenarios(w=(1e-4, 1.0))


@pytest.mark.parametrize("eps", [np.float32(1.0), np.float64(1.0), np.int64(1), 1, 1.0])
def test_numpy_scalars_are_numbers(eps):
    opts = ModelOptions(eps=eps, delta=np.float32(0.001), phi_eps=np.float64(0.001))
    assert opts.eps == 1.0
    assert type(opts.eps) is float
    assert type(opts.delta) is float


@pytest.mark.parametrize("eps", [True, "1.0", np.array([1.0])])
def test_what_is_not_a_number_is_still_refused(eps):
    with pytest.raises(ValueError, match="eps must be None"):
        ModelOptions(eps=eps)
