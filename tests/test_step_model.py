"""``step-model``: the step oracle's search from the identified state, on the model."""

import numpy as np
import pytest

from agents.baselines.step_model import StepModel, square_fit
from agents.baselines.tracking import HeldTuning, StepOracle
from agents.common import registry
from agents.common.tracking_episodes import TEST_SEED0, run_tuner
from servo_env.model.signals import KINDS, command_batch, pack_input

H = 13.87 / 16  # the env's sample spacing in t*


def test_square_fit_finds_the_wave_and_its_next_edge():
    w, phase = 0.3, 0.7
    t = (np.arange(64) - 63) * H  # four intervals, newest sample at t = 0
    truth = pack_input(1, kind="square", v_off=0.2, v_amp=0.05, w=w, phase=phase)
    y = command_batch(t[None, :], truth)
    fit = square_fit(y, np.ones_like(y, bool), H)
    assert fit["ok"][0]
    assert fit["v_off"][0] == pytest.approx(0.2)
    assert fit["v_amp"][0] == pytest.approx(0.05)
    # edges are known to half a sample: the half period within a sample of three edges
    assert np.pi / fit["w"][0] == pytest.approx(np.pi / w, abs=H)
    ahead = np.arange(1, 17)[None, :] * H
    forecast = pack_input(
        1, kind="square", v_off=0.2, v_amp=0.05, w=fit["w"][0], phase=fit["phase"][0]
    )
    got, want = command_batch(ahead, forecast), command_batch(ahead, truth)
    # the coming interval's levels, its edge included, but for a sample at the edge
    assert np.count_nonzero(np.abs(got - want) > 1e-9) <= 1
    # a step is not a square wave: one edge
    step = np.where(t < -20, 0.1, 0.2)[None, :]
    assert not square_fit(step, np.ones_like(step, bool), H)["ok"][0]


def test_the_forecast_extrapolates_a_sine_reference():
    """The sine fitted to the window, carried into the coming interval, is the reference."""
    from servo_env.envs.tracking.envs import ServoTrackingVectorEnv

    env = ServoTrackingVectorEnv(2, waveform="sine", autoreset_mode="Disabled")
    obs, info = env.reset(seed=[TEST_SEED0, TEST_SEED0 + 1])
    tuner = StepModel()
    tuner.reset(2)
    u = np.zeros((2, 2), np.float32)
    for _ in range(4):
        tuner(env.interface, obs, info)
        obs, _, _, _, info = env.step(u)
    tuner(env.interface, obs, info)  # its window holds the four intervals before
    layout = env.interface.observations
    inp = tuner._forecast(layout.decode(obs.astype(float))["cmd"])
    assert (inp[:, 0] == KINDS["sine"]).all()
    obs, *_ = env.step(u)
    ref = layout.decode(obs.astype(float))["cmd"]
    got = command_batch(np.broadcast_to(tuner._times, ref.shape).copy(), inp)
    # over a scenario ramp the extrapolated amplitude and phase drift a little
    assert np.abs(got - ref).max() < 0.005


@pytest.mark.slow
@pytest.mark.parametrize("waveform", ["sine", "square"])
def test_step_model_beats_a_held_tuning_and_trails_the_oracle(waveform):
    """Four test episodes of one waveform: above the thesis's tuning held, below the
    clairvoyant step oracle, as a causal tuner of the model should be."""
    seeds = [TEST_SEED0 + i for i in range(4)]
    kw = {"waveform": waveform}
    got = {
        name: run_tuner(t, seeds, kw)["return"].mean()
        for name, t in (
            ("step-model", StepModel()),
            ("held", HeldTuning(1.0, 0.05)),  # best-fixed's tuning of the shipped runs
            ("step-oracle", StepOracle()),
        )
    }
    assert got["held"] < got["step-model"] < got["step-oracle"], got


def test_it_is_registered_as_a_model_based_tuner():
    s = registry.spec("step-model", registry.TRACKING)
    assert s.uses == "model"
    assert isinstance(registry.make("step-model", env_id=registry.TRACKING), StepModel)
