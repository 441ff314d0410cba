"""Model options: the thesis's equations by default, the vacuum floor one flag away.

Covers ModelOptions itself, its path through the analyses' CLIs and the env, and the
ablation that shows which open choice moves the thesis's chapter 5-7 numbers.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import servo_env
from servo_env.analysis import ablation
from servo_env.atlas.atlas import Atlas, default_path
from servo_env.cli import atlas as atlas_mod
from servo_env.cli import bode
from servo_env.model.options import ModelOptions


def test_defaults_are_the_thesis_model():
    m = ModelOptions()
    assert m.cavitation is False
    assert m.label() == "thesis"
    assert ModelOptions(cavitation=True).label() == "vacuum floor"
    assert ModelOptions(delta=5e-4).label() == "thesis, delta 0.0005"


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"cavitation": 1}, "cavitation must be True or False"),
        ({"cavitation": "yes"}, "cavitation must be True or False"),
        ({"delta": 0.0}, "delta"),
        ({"delta": "1e-3"}, "delta must be a number"),
        ({"phi_eps": -1.0}, "phi_eps"),
        ({"phi_eps": True}, "phi_eps must be a number"),
    ],
)
def test_bad_options_are_named(kw, msg):
    with pytest.raises(ValueError, match=msg):
        ModelOptions(**kw)


def test_from_dict_refuses_unknown_keys():
    with pytest.raises(ValueError, match="unknown model options"):
        ModelOptions.from_dict({"cavitation": False, "p_floor": -0.1})
    assert ModelOptions.from_dict(ModelOptions(cavitation=True).as_dict()).cavitation


def test_shipped_atlases_name_their_models():
    assert Atlas.load(default_path(False)).model == ModelOptions()
    assert Atlas.load(default_path(True)).model == ModelOptions(cavitation=True)


def test_env_refuses_an_atlas_of_the_other_model():
    with pytest.raises(ValueError, match="atlas was computed with cavitation=False"):
        gym.make("servo_env/ServoTuning-v1", cavitation=True, atlas=str(default_path(False)))
    with pytest.raises(ValueError, match="atlas was computed with cavitation=True"):
        gym.make("servo_env/ServoTuning-v1", atlas=str(default_path(True)))
    with pytest.raises(ValueError, match="cavitation must be a bool"):
        gym.make("servo_env/ServoTuning-v1", cavitation=1)


def test_floored_env_runs_its_own_plant_and_atlas():
    """cavitation=True: the floored plant (its column set) scored by its own atlas.  At a
    wide tuning (peak margin binding) the same seed and actions give a different
    reward: the floor lowers the resonance peak (by 0.026 dB here).  The gain
    advantage is the same to 1e-6 dB: the static characteristic stays above the
    floor, and both atlases share their grid."""
    envs = {
        c: gym.make("servo_env/ServoTuning-v1", cavitation=c, initial_tuning=(0.513, 0.1))
        for c in (False, True)
    }
    out = {}
    for c, env in envs.items():
        core = env.unwrapped._core
        assert core.atlas.model.cavitation is c
        assert core.prm[0, servo_env.model.packing.P_CAVITATION] == float(c)
        env.reset(seed=3)
        steps = [env.step(np.array([0.9, -0.6], np.float32)) for _ in range(3)]
        out[c] = {
            k: np.array([st[4][k] for st in steps]) for k in ("gain_advantage_db", "peak_margin_db")
        }
        out[c]["reward"] = np.array([st[1] for st in steps])
    assert np.all(np.isfinite(out[True]["reward"]))
    np.testing.assert_allclose(
        out[True]["gain_advantage_db"], out[False]["gain_advantage_db"], rtol=0, atol=1e-6
    )
    assert np.all(out[True]["peak_margin_db"] - out[False]["peak_margin_db"] > 0.01)
    assert np.all(out[True]["reward"] != out[False]["reward"])


def test_bode_cli_tags_and_validation(tmp_path, capsys):
    js = tmp_path / "b.json"
    assert (
        bode.main(
            [
                "--curve",
                "new:0.513:0.1",
                "--curve",
                "new:0.513:0.1:floor",
                "--w",
                "0.3:0.6:4",
                "--json",
                str(js),
            ]
        )
        == 0
    )
    curves = json.loads(js.read_text())["curves"]
    assert [c["model"]["cavitation"] for c in curves] == [False, True]
    assert "(vacuum floor)" in curves[1]["label"]
    # The floor lowers the 6-turn resonance (0.467 -> 0.315) and its peak.
    assert curves[1]["w_peak"] < curves[0]["w_peak"] - 0.1
    for bad, msg in (
        ("0.05:3:0", "N in"),
        ("3:0.05:10", "START < STOP"),
        ("0:3:10", "START < STOP"),
        ("a:b:c", "START:STOP:N"),
    ):
        with pytest.raises(SystemExit) as e:
            bode.main(["--w", bad])
        assert e.value.code == 2
        assert msg in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bode.main(["--curve", "new:0.5:0.1:vacuum"])


def test_atlas_cli_requires_out_and_protects_the_package(capsys):
    with pytest.raises(SystemExit) as e:
        atlas_mod.main([])
    assert e.value.code == 2
    for cav in (False, True):
        with pytest.raises(SystemExit) as e:
            atlas_mod.main(["--out", str(default_path(cav)), "--quick"])
        assert e.value.code == 2
        assert "--overwrite-package" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        atlas_mod.main(["--out", "x.npz", "--quick", "--coarse"])
    assert e.value.code == 2
    assert "give one" in capsys.readouterr().err


@pytest.mark.slow
def test_ablation_only_the_floor_moves_the_thesis_numbers():
    """The ablation (README, "Where the model and the thesis differ"): the thesis's model
    agrees with every chapter 5-7 reading; delta halved or doubled and phi_eps a tenth
    move nothing past the readings' tolerances (the largest shifts: conventional w_d*
    0.007 and upper boundary 0.001); the vacuum floor moves the new configuration's
    resonance (0.45-0.48 -> 0.31-0.34), the 6-turn verdict and the upper boundary."""
    rows = {name: ablation.chapter_numbers(m) for name, m in ablation.VARIANTS.items()}
    for name in ("thesis (default)", "delta / 2", "delta x 2", "phi_eps / 10"):
        assert all(ablation.agrees(k, v) for k, v in rows[name].items()), (name, rows[name])
    base = rows["thesis (default)"]
    for name in ("delta / 2", "delta x 2", "phi_eps / 10"):
        for k in ("conv_w", "w_379", "w_513", "w_920", "lower_010", "upper_010"):
            assert abs(rows[name][k] - base[k]) < 0.01, (name, k)
    floor = rows["vacuum floor"]
    failed = {k for k, v in floor.items() if not ablation.agrees(k, v)}
    assert {"w_379", "w_513", "w_920", "six_over_pc", "upper_010"} <= failed


def test_relief_rule_and_dcv_never_act_at_the_thesis_input():
    """At every tested tuning's resonance the relief drop stays positive (the no-reverse
    rule never acts, so the alternative rule gives the same equations on the trajectory),
    the spool stays open (the DCV never switches), and the inlet chamber of the wider
    tunings dips below tank pressure (to -0.19 P_s at 6 turns, 100 psi)."""
    eng = ablation.engagement(x0=(0.379, 0.513), p_r=(0.1,))
    new = [e for e in eng if e["x0"] is not None]
    assert all(e["relief_drop_min"] > 0 and e["x_v_min"] > 0.05 for e in new)
    six = next(e for e in new if e["x0"] == 0.513)
    assert six["p1_min"] == pytest.approx(-0.19, abs=0.02)
