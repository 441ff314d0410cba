"""Residual tuning: zero correction is the base, the true condition makes it the oracle."""

import numpy as np
import pytest

from agents.baselines.receding import ZoneMPCController
from agents.common.settings import options
from agents.learning import imitation, teachers
from agents.learning.residual import UNITS, ResidualTuning
from agents.runs.errors import RunError
from agents.runs.hyperparams import resolve
from servo_env.envs.interface import INFO_CONDITION
from servo_env.envs.sb3 import ServoTuningVecEnv

REALISTIC = options("realistic")


def fresh(n=2, seed=5, **kw):
    env = ServoTuningVecEnv(num_envs=n, **{**REALISTIC, **kw})
    env.seed(seed)
    return env


FIT = {"input_fit": True}
RAMP = {"input_fit": True, "load_ramp": True}


@pytest.mark.parametrize(
    ("base", "corrects", "ident"),
    [
        ("zone-mpc", "condition", {}),
        ("zone-adaptive", "condition", {}),
        ("zone-mpc", "action", {}),
        ("zone-mpc", "action", RAMP),
        ("zone-adaptive", "action", {}),
    ],
)
def test_zero_correction_is_the_base_step_for_step(base, corrects, ident):
    from agents.baselines.controllers import ZoneAdaptiveController

    plain = fresh()
    ctrl = ZoneMPCController(plain, **RAMP) if base == "zone-mpc" else ZoneAdaptiveController(plain)
    obs, starts = plain.reset(), np.ones(2, bool)
    wrapped = ResidualTuning(fresh(), scale=0.5, base=base, corrects=corrects, **ident)
    width = 4 if corrects == "condition" else 2
    assert wrapped.action_space.shape == (width,)
    wrapped.reset()
    # the base is the registered tuner, named flags or not
    assert (wrapped.ctrl._ident.sine is not None) is (base == "zone-mpc")
    assert wrapped.ctrl._ident.load_ramp is (base == "zone-mpc")
    for _ in range(6):
        act, _ = ctrl.predict(obs, episode_start=starts)
        obs, r, starts, _ = plain.step(act)
        _, wr, _, _ = wrapped.step(np.zeros((2, width)))
        np.testing.assert_array_equal(wr, r)


def test_the_true_condition_makes_it_the_rate_aware_oracle():
    """Corrected to the true condition, zone-mpc sends what zone-oracle-mpc sends."""
    env = fresh()
    wrapped = ResidualTuning(env, scale=2.0, base="zone-mpc", corrects="condition")
    wrapped.reset()
    oracle = ZoneMPCController(env, oracle=True)
    rng = np.random.default_rng(0)
    infos = None
    for k in range(8):
        if k < 4:  # let the identification fill its window
            _, _, _, infos = wrapped.step(rng.uniform(-0.1, 0.1, (2, 4)))
            continue
        true = np.array([[i["condition"][q] for q in INFO_CONDITION] for i in infos])
        a = wrapped.correction(true)
        inside = (np.abs(a) < 1).all(axis=1)
        want = oracle.oracle_actions(infos)
        _, _, _, infos = wrapped.step(a)
        # the wrapper sent the oracle's plan, which lies within one step's reach
        assert inside.any()
        np.testing.assert_allclose(env.core.u[inside], want[inside], atol=1e-6)


def test_resolve_names_the_target_and_the_base_as_registered():
    res = resolve({"residual": "dict(scale=0.5, base='zone-mpc', corrects='condition')"})
    assert res.residual == {"scale": 0.5, "base": "zone-mpc", "corrects": "condition"}
    assert resolve({"residual": {"scale": 0.25}}).residual == {
        "scale": 0.25,
        "base": "zone-adaptive",
    }
    with pytest.raises(RunError, match=r"corrects must be one of \('action', 'condition'\)"):
        resolve({"residual": {"corrects": "gain"}})
    # the base is the registered tuner: a flag may describe it, never switch it
    fit = resolve({"residual": "dict(scale=0.25, base='zone-mpc', input_fit=True)"}).residual
    assert fit == {"scale": 0.25, "base": "zone-mpc", "input_fit": True}
    ramp = resolve({"residual": "dict(base='zone-mpc', input_fit=True, load_ramp=True)"})
    assert ramp.residual == {"scale": 0.25, "base": "zone-mpc", **RAMP}
    for base, flag, v in (("zone-mpc", "input_fit", False), ("zone-adaptive", "load_ramp", True)):
        with pytest.raises(RunError, match=f"registered tuner, whose {flag} is {not v}"):
            resolve({"residual": {"base": base, flag: v}})
        with pytest.raises(ValueError, match=f"registered tuner, whose {flag} is {not v}"):
            ResidualTuning(fresh(n=1), base=base, **{flag: v})
    with pytest.raises(RunError, match="residual input_fit must be True or False"):
        resolve({"residual": {"input_fit": "yes"}})
    with pytest.raises(ValueError, match="residual input_fit must be True or False"):
        ResidualTuning(fresh(n=1), input_fit=1)
    with pytest.raises(RunError, match="residual load_ramp must be True or False"):
        resolve({"residual": {"load_ramp": 1}})
    with pytest.raises(RunError, match="residual must be a mapping of scale"):
        resolve({"residual": {"load_rampe": True}})
    with pytest.raises(ValueError, match="residual load_ramp must be True or False"):
        ResidualTuning(fresh(n=1), load_ramp="no")
    with pytest.raises(ValueError, match="residual corrects must be one of"):
        ResidualTuning(fresh(n=1), corrects="gain")


def test_the_student_is_fitted_to_the_true_condition():
    from stable_baselines3 import PPO

    from agents.learning.rl import make_vec_env
    from agents.learning.start import zero_mean_action

    venv = make_vec_env(
        2,
        5,
        frame_stack=4,
        residual={"scale": 0.5, "base": "zone-mpc", "corrects": "condition"},
        env_kwargs=REALISTIC,
    )
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu")
    zero_mean_action(model)
    teacher = teachers.ConditionTeacher(venv.unwrapped)
    data = imitation.collect(model, venv, teacher, 6, 1.0, np.random.default_rng(0), {})
    assert data["teacher"].shape == (12, 4)
    assert data["base"].shape == (12, 4)
    y = imitation.imitation_targets(venv, data)
    assert (np.abs(y) <= 1).all()
    inside = (np.abs(y) < 1).all(axis=1)
    assert inside.any()
    back = data["base"] + 0.5 * y * UNITS
    np.testing.assert_allclose(back[inside], data["teacher"][inside], rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="objective='imitate'"):
        imitation.train_student(model, venv, objective="margin", rounds=1, steps_per_round=1)
