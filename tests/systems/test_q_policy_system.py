"""QPolicySystem: periodic held decisions equal to the policy's, bad state -> zero + flag."""

import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "learning"))
from _learning_toys import toy_data  # noqa: E402

from drake_phri.learning.artifacts import ArtifactError  # noqa: E402
from drake_phri.learning.costs import QuadraticCost  # noqa: E402
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig  # noqa: E402
from drake_phri.learning.policy import UCBPolicy  # noqa: E402
from drake_phri.learning.q_function import GPQFunction, QConfig  # noqa: E402
from drake_phri.systems.q_policy_system import QPolicySystem  # noqa: E402

XI = np.array([0.1, 0.1, 0.2])


@pytest.fixture(scope="module")
def policy():
    data = toy_data(120, seed=2)
    fm = ForwardModel(ForwardModelConfig(n_restarts=0)).fit(data)
    mu, cov = fm.predict_batch(data.states, data.actions)
    q = GPQFunction(QConfig(n_restarts=0))
    q.initialise(data.inputs, QuadraticCost().expected(mu, cov))
    return UCBPolicy.from_q(q), data


def _run(system, states, times, t_end):
    """Feeds a piecewise-constant state trajectory; logs action, q_ucb, invalid_input."""
    builder = DiagramBuilder()
    # ZeroOrderHold drops the last sample's segment: repeat the last state one second later.
    times = np.append(times, times[-1] + 1.0)
    states = np.vstack([states, states[-1]])
    src = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, states.T)))
    builder.AddSystem(system)
    builder.Connect(src.get_output_port(), system.GetInputPort("state"))
    logs = {}
    for name in ("action", "q_ucb", "invalid_input"):
        port = system.GetOutputPort(name)
        logs[name] = builder.AddSystem(VectorLogSink(port.size(), 0.05))
        builder.Connect(port, logs[name].get_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(t_end)
    ctx = sim.get_context()
    return {k: v.FindLog(ctx) for k, v in logs.items()}


def test_ports_and_period(policy):
    pol, _ = policy
    sys_ = QPolicySystem(pol, control_period=0.25)
    assert sys_.GetInputPort("state").size() == 7
    assert [sys_.GetOutputPort(n).size() for n in ("action", "q_ucb", "invalid_input")] == [3, 2, 1]
    timing = sys_.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == 0.25 and timing.offset_sec() == 0.0


def test_decisions_are_the_policys_and_are_held_between_ticks(policy):
    pol, data = policy
    states = data.states[[5, 30, 60, 90, 110]]
    times = np.array([0.0, 0.15, 0.4, 0.65, 0.9])  # state k is on at tick 0.25 k
    logs = _run(QPolicySystem(pol, 0.25), states, times, 1.2)
    t = logs["action"].sample_times()
    a = logs["action"].data().T
    # Reference: the same policy object deciding the same states, warm-started like the system.
    pol.reset()
    ref, prev = [], np.zeros(3)
    for s in states:
        d = pol.decide(s, previous=prev)
        ref.append(d.action)
        prev = d.action
    for k in range(5):
        # Between tick k (0.25 k) and the next, the output is decision k, held.
        window = (t > 0.25 * k + 1e-9) & (t < 0.25 * (k + 1) - 1e-9)
        assert window.any()
        np.testing.assert_allclose(a[window], np.tile(ref[k], (window.sum(), 1)), rtol=0, atol=0)
    assert np.all(np.abs(a) <= XI)
    assert np.all(logs["invalid_input"].data() == 0.0)
    assert np.all(np.isfinite(logs["q_ucb"].data()[:, t > 0.01]))


def test_non_finite_state_gives_zero_action_nan_q_and_flag(policy):
    pol, data = policy
    bad = data.states[10].copy()
    bad[4] = np.nan
    states = np.vstack([data.states[10], bad, data.states[20]])
    logs = _run(QPolicySystem(pol, 0.25), states, np.array([0.0, 0.15, 0.4]), 0.7)
    t = logs["action"].sample_times()
    mid = (t > 0.26) & (t < 0.49)
    np.testing.assert_array_equal(logs["action"].data()[:, mid], 0.0)
    assert np.all(logs["invalid_input"].data()[:, mid] == 1.0)
    assert np.all(np.isnan(logs["q_ucb"].data()[:, mid]))
    after = t > 0.51  # recovers at the next tick with a finite state
    assert np.all(logs["invalid_input"].data()[:, after] == 0.0)


def test_from_artifact_decides_like_the_policy(policy, tmp_path):
    pol, data = policy
    pol.save(tmp_path / "p.npz")
    states = data.states[[3, 33, 66]]
    times = np.array([0.0, 0.15, 0.4])
    pol.reset()  # a fresh run: the loaded copy latches its pivot line anew too
    a = _run(QPolicySystem(pol, 0.25), states, times, 0.7)["action"].data()
    b = _run(QPolicySystem.from_artifact(tmp_path / "p.npz", 0.25), states, times, 0.7)
    np.testing.assert_array_equal(a, b["action"].data())
    (tmp_path / "x.npz").write_text("not a policy")
    with pytest.raises(ArtifactError, match="x.npz"):
        QPolicySystem.from_artifact(tmp_path / "x.npz", 0.25)


def test_rejects_bad_arguments(policy):
    pol, _ = policy
    with pytest.raises(ValueError, match="control_period"):
        QPolicySystem(pol, 0.0)
    with pytest.raises(TypeError, match="learning Policy"):
        QPolicySystem(object(), 0.25)
