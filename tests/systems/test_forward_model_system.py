"""ForwardModelSystem: outputs equal the model's prediction; non-finite input -> nan."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "learning"))
from _learning_toys import toy_data  # noqa: E402

from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig  # noqa: E402
from drake_phri.systems.forward_model_system import ForwardModelSystem  # noqa: E402


@pytest.fixture(scope="module")
def model():
    data = toy_data(80, seed=1)
    return ForwardModel(ForwardModelConfig(n_restarts=0)).fit(data), data


def test_outputs_are_the_models_mean_and_std(model):
    fm, data = model
    system = ForwardModelSystem(fm)
    assert system.GetInputPort("state").size() == 7
    assert system.GetInputPort("action").size() == 3
    ctx = system.CreateDefaultContext()
    for k in (0, 17, 55):
        system.GetInputPort("state").FixValue(ctx, data.states[k])
        system.GetInputPort("action").FixValue(ctx, data.actions[k])
        mean, cov = fm.predict(data.states[k], data.actions[k])
        np.testing.assert_array_equal(system.GetOutputPort("next_state_mean").Eval(ctx), mean)
        np.testing.assert_array_equal(
            system.GetOutputPort("next_state_std").Eval(ctx), np.sqrt(np.diag(cov))
        )
    # The prediction is close to what happened (one step of the toy).
    np.testing.assert_allclose(
        system.GetOutputPort("next_state_mean").Eval(ctx)[[0, 1, 2]],
        data.next_states[55, [0, 1, 2]],
        atol=2e-3,
    )


def test_non_finite_input_gives_nan(model):
    fm, data = model
    system = ForwardModelSystem(fm)
    ctx = system.CreateDefaultContext()
    s = data.states[0].copy()
    s[2] = np.inf
    system.GetInputPort("state").FixValue(ctx, s)
    system.GetInputPort("action").FixValue(ctx, data.actions[0])
    assert np.all(np.isnan(system.GetOutputPort("next_state_mean").Eval(ctx)))
    assert np.all(np.isnan(system.GetOutputPort("next_state_std").Eval(ctx)))


def test_needs_a_fitted_model():
    with pytest.raises(ValueError, match="fitted"):
        ForwardModelSystem(ForwardModel())


def _tick(system, ctx):
    """The system's periodic update at the context's time, applied."""
    ctx.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(ctx).value())


def test_with_a_control_period_it_predicts_from_the_state_latched_at_the_tick(model):
    fm, data = model
    system = ForwardModelSystem(fm, control_period=0.25)
    assert system.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.25
    ctx = system.CreateDefaultContext()
    state, action = system.GetInputPort("state"), system.GetInputPort("action")
    mean, std = system.GetOutputPort("next_state_mean"), system.GetOutputPort("next_state_std")
    state.FixValue(ctx, data.states[3])
    action.FixValue(ctx, data.actions[3])
    assert np.all(np.isnan(mean.Eval(ctx))) and np.all(np.isnan(std.Eval(ctx)))  # no tick yet
    _tick(system, ctx)
    expected, cov = fm.predict(data.states[3], data.actions[3])
    np.testing.assert_array_equal(mean.Eval(ctx), expected)
    np.testing.assert_array_equal(std.Eval(ctx), np.sqrt(np.diag(cov)))
    state.FixValue(ctx, data.states[40])  # the state moves on between ticks: not read
    np.testing.assert_array_equal(mean.Eval(ctx), expected)
    action.FixValue(ctx, data.actions[40])  # the command is read as it is now
    np.testing.assert_array_equal(mean.Eval(ctx), fm.predict(data.states[3], data.actions[40])[0])
    _tick(system, ctx)
    np.testing.assert_array_equal(mean.Eval(ctx), fm.predict(data.states[40], data.actions[40])[0])


def test_a_latched_non_finite_state_gives_nan_until_the_next_tick(model):
    fm, data = model
    system = ForwardModelSystem(fm, control_period=0.25)
    ctx = system.CreateDefaultContext()
    s = data.states[0].copy()
    s[4] = np.nan
    system.GetInputPort("state").FixValue(ctx, s)
    system.GetInputPort("action").FixValue(ctx, data.actions[0])
    _tick(system, ctx)
    assert np.all(np.isnan(system.GetOutputPort("next_state_mean").Eval(ctx)))
    system.GetInputPort("state").FixValue(ctx, data.states[0])
    _tick(system, ctx)
    assert np.all(np.isfinite(system.GetOutputPort("next_state_std").Eval(ctx)))


def test_a_bad_control_period_is_refused(model):
    with pytest.raises(ValueError, match="control_period"):
        ForwardModelSystem(model[0], control_period=0.0)
