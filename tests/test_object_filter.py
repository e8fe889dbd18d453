"""ObjectFilter on its own: fixed detections, one forced update or a Simulator."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_belief.errors import InvalidSensorDataError
from drake_belief.objects import BoxPart, Detection, ObjectSpec, ObjectType
from drake_belief.poses import pose_to_matrix
from drake_belief.systems import ObjectFilter
from drake_belief.systems.messages import ObjectBeliefMessage

CAR = (0.10, 0.05, 0.05)


def train_spec(name="train", prior=(0.5, 0.5), initial_pose=(0.0, 0.0, 0.0, 0.0), initial_covariance=None):
    one = ObjectType("one car", (BoxPart(CAR),))
    two = ObjectType("two cars", (BoxPart(CAR), BoxPart(CAR, pose_to_matrix([-0.12, 0.0, 0.0, 0.0]))))
    kwargs = {} if initial_covariance is None else {"initial_covariance": initial_covariance}
    return ObjectSpec(name, (one, two), prior, initial_pose=initial_pose, **kwargs)


def detection(pose=(0.5, 0.2, 0.1, 0.3), covariance=None, likelihoods=(0.8, 0.2), name="train", time=None):
    covariance = np.diag([1e-4, 1e-4, 1e-4, 1e-2]) if covariance is None else covariance
    return Detection(
        name, np.array(pose, dtype=float), np.asarray(covariance, dtype=float), np.array(likelihoods), time=time
    )


def step(dut, context):
    dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())


def test_ports_and_initial_belief():
    dut = ObjectFilter([train_spec(prior=(3.0, 1.0))], 0.1)
    assert dut.get_input_port(0).get_name() == "detections"
    assert dut.get_output_port(0).get_name() == "object_belief"
    context = dut.CreateDefaultContext()
    belief = dut.get_output_port(0).Eval(context)
    assert isinstance(belief, ObjectBeliefMessage)
    np.testing.assert_allclose(belief.type_probabilities[0], [0.75, 0.25])
    assert belief.means[0].shape == (2, 4) and belief.covariances[0].shape == (2, 4, 4)
    assert belief.num_detections.tolist() == [0]


def test_one_detection_is_a_kalman_step_and_a_bayes_step():
    P0 = np.diag([1.0, 1.0, 1.0, 10.0])
    R = np.diag([1e-2, 2e-2, 3e-2, 1e-1])
    dut = ObjectFilter([train_spec()], 0.1, process_noise=(0, 0, 0, 0))
    context = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(context, [detection(covariance=R)])
    step(dut, context)
    belief = dut.get_output_port(0).Eval(context)
    gain = np.diag(P0) / (np.diag(P0) + np.diag(R))
    expected_mean = gain * np.array([0.5, 0.2, 0.1, 0.3])
    for t in range(2):
        np.testing.assert_allclose(belief.means[0][t], expected_mean, rtol=1e-12)
        np.testing.assert_allclose(belief.covariances[0][t], np.diag((1 - gain) * np.diag(P0)), rtol=1e-12)
    # Both types had the same Gaussian, so only the type likelihoods move the type probabilities.
    np.testing.assert_allclose(belief.type_probabilities[0], [0.8, 0.2])
    assert belief.num_detections.tolist() == [1]


def test_repeated_detections_converge_and_simulator_runs_the_periodic_update():
    dut = ObjectFilter([train_spec()], 0.1, process_noise=(0, 0, 0, 0))
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    dut.get_input_port(0).FixValue(context, [detection(likelihoods=(0.6, 0.4))])
    simulator.AdvanceTo(0.35)  # updates at 0, 0.1, 0.2, 0.3
    belief = dut.get_output_port(0).Eval(context)
    assert belief.num_detections.tolist() == [4]
    np.testing.assert_allclose(belief.type_probabilities[0][0], 0.6**4 / (0.6**4 + 0.4**4))
    np.testing.assert_allclose(belief.means[0][0], [0.5, 0.2, 0.1, 0.3], atol=2e-3)


def test_timed_detection_is_integrated_once():
    dut = ObjectFilter([train_spec()], 0.1)
    context = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(context, [detection(time=0.0)])
    step(dut, context)
    step(dut, context)
    assert dut.get_output_port(0).Eval(context).num_detections.tolist() == [1]
    dut.get_input_port(0).FixValue(context, [detection(time=0.5)])
    step(dut, context)
    assert dut.get_output_port(0).Eval(context).num_detections.tolist() == [2]


def test_no_detections_and_gaps_only_grow_the_covariance():
    spec = train_spec(initial_covariance=np.diag([0.1, 0.1, 0.1, 0.1]))
    dut = ObjectFilter([spec, train_spec("other")], 0.5, process_noise=(0.1, 0.1, 0.1, 0.1))
    simulator = Simulator(dut)  # detections port unconnected
    simulator.AdvanceTo(1.2)  # updates at 0, 0.5, 1.0
    belief = dut.get_output_port(0).Eval(simulator.get_context())
    np.testing.assert_allclose(np.diag(belief.covariances[0][0]), 0.1 + 3 * 0.5 * 0.01)
    np.testing.assert_allclose(belief.means[0], 0.0)
    # A detection of one object only, then a gap (empty list).
    context = simulator.get_mutable_context()
    dut.get_input_port(0).FixValue(context, [detection(name="other")])
    step(dut, context)
    dut.get_input_port(0).FixValue(context, [])
    step(dut, context)
    belief = dut.get_output_port(0).Eval(context)
    assert belief.num_detections.tolist() == [0, 1]


def test_state_is_in_the_context():
    dut = ObjectFilter([train_spec()], 0.1)
    context_a = dut.CreateDefaultContext()
    context_b = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(context_a, [detection()])
    step(dut, context_a)
    assert dut.get_output_port(0).Eval(context_a).num_detections.tolist() == [1]
    assert dut.get_output_port(0).Eval(context_b).num_detections.tolist() == [0]
    clone = context_a.Clone()
    step(dut, context_a)
    assert dut.get_output_port(0).Eval(clone).num_detections.tolist() == [1]


@pytest.mark.parametrize(
    "bad, match",
    [
        (detection(name="ghost"), "unknown object 'ghost'"),
        (detection(covariance=np.diag([1.0, 1.0, -1.0, 1.0])), "positive-definite"),
        (detection(covariance=np.ones((4, 4))), "positive-definite"),
        (detection(covariance=np.eye(3)), "positive-definite"),
        (detection(pose=(0.0, np.nan, 0.0, 0.0)), "finite"),
        (detection(likelihoods=(1.0,)), "type likelihoods"),
        (detection(likelihoods=(0.0, 0.0)), "all zero"),
    ],
)
def test_bad_detection_is_named_at_the_port(bad, match):
    dut = ObjectFilter([train_spec()], 0.1)
    context = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(context, [detection(), bad])
    with pytest.raises(InvalidSensorDataError, match=match) as info:
        step(dut, context)
    assert "'detections'" in str(info.value) and "detection 1" in str(info.value)
    # Nothing was integrated (not even the good first detection).
    assert dut.get_output_port(0).Eval(context).num_detections.tolist() == [0]


def test_bad_object_descriptions_are_rejected():
    with pytest.raises(ValueError, match="appears twice"):
        ObjectFilter([train_spec(), train_spec()], 0.1)
    with pytest.raises(ValueError, match="type prior"):
        ObjectFilter([train_spec(prior=(1.0,))], 0.1)
    with pytest.raises(ValueError, match="initial covariance"):
        ObjectFilter([train_spec(initial_covariance=np.zeros((4, 4)))], 0.1)
    with pytest.raises(ValueError, match="period"):
        ObjectFilter([train_spec()], 0.0)


def gaussian_log_density(x, mean, covariance):
    """log N(x; mean, covariance), written out (the closed form the filter's Bayes step must match)."""
    difference = np.asarray(x, dtype=float) - mean
    return float(
        -0.5 * (difference @ np.linalg.inv(covariance) @ difference + np.log(np.linalg.det(2.0 * np.pi * covariance)))
    )


def test_type_update_weighs_each_types_own_gaussian():
    """P(t | z) ∝ P(t) · L_t · N(z; mu_t, P_t + R), with a different mean and covariance per type."""
    dut = ObjectFilter([train_spec(prior=(0.3, 0.7))], 0.1, process_noise=(0, 0, 0, 0))
    context = dut.CreateDefaultContext()
    state = dut.get_filter_state(context).copy()
    means = np.array([[0.5, 0.2, 0.1, 0.3], [0.45, 0.3, 0.1, 0.1]])
    covariances = np.array([np.diag([0.01, 0.01, 0.01, 0.1]), np.diag([0.02, 0.005, 0.01, 0.2])])
    state.means[0, :2] = means
    state.covariances[0, :2] = covariances
    dut.set_filter_state(context, state)
    R = np.diag([1e-3, 2e-3, 1e-3, 1e-2])
    z = np.array([0.48, 0.22, 0.11, 0.25])
    likelihoods = np.array([0.4, 0.6])
    dut.get_input_port(0).FixValue(context, [detection(pose=z, covariance=R, likelihoods=likelihoods)])
    step(dut, context)
    log_weights = (
        np.log([0.3, 0.7])
        + np.log(likelihoods)
        + [gaussian_log_density(z, means[t], covariances[t] + R) for t in range(2)]
    )
    expected = np.exp(log_weights - log_weights.max())
    expected /= expected.sum()
    belief = dut.get_output_port(0).Eval(context)
    np.testing.assert_allclose(belief.type_probabilities[0], expected, rtol=1e-10)
    assert abs(expected[0] - 0.3 * 0.4 / (0.3 * 0.4 + 0.7 * 0.6)) > 0.1  # the pose term matters here
    # Each type's Gaussian got its own Kalman step.
    for t in range(2):
        gain = covariances[t] @ np.linalg.inv(covariances[t] + R)
        np.testing.assert_allclose(belief.means[0][t], means[t] + gain @ (z - means[t]), rtol=1e-12)


def test_a_detection_covariance_is_used_symmetrised():
    R = np.diag([1e-2, 2e-2, 3e-2, 1e-1])
    R[0, 1] = 1e-3
    R[1, 0] = 1e-3 + 5e-13  # asymmetric within the validation's tolerance
    results = []
    for covariance in (R, 0.5 * (R + R.T)):
        dut = ObjectFilter([train_spec()], 0.1, process_noise=(0, 0, 0, 0))
        context = dut.CreateDefaultContext()
        dut.get_input_port(0).FixValue(context, [detection(covariance=covariance)])
        step(dut, context)
        results.append(dut.get_filter_state(context))
    np.testing.assert_array_equal(results[0].means, results[1].means)
    np.testing.assert_array_equal(results[0].covariances, results[1].covariances)


@pytest.mark.parametrize(
    "times, integrated",
    [((2.0, 2.0), 1), ((2.0, 1.5), 1), ((1.5, 2.0), 2), ((None, None), 2), ((1.0, None, 1.0), 2)],
)
def test_a_timed_detection_is_integrated_only_when_newer_than_every_one_before(times, integrated):
    dut = ObjectFilter([train_spec()], 0.1)
    context = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(context, [detection(time=t) for t in times])
    step(dut, context)
    assert dut.get_filter_state(context).num_detections.tolist() == [integrated]
    # The same list on the next step adds only the untimed ones.
    step(dut, context)
    untimed = sum(t is None for t in times)
    assert dut.get_filter_state(context).num_detections.tolist() == [integrated + untimed]


@pytest.mark.parametrize(
    "bad, match",
    [
        (detection(time="soon"), "time 'soon'"),
        (detection(time=True), "time True"),
        (detection(likelihoods=("high", "low")), "type likelihoods .* not numbers"),
        (Detection("train", ("a", 0, 0, 0), np.eye(4), np.ones(2)), "pose .* not numbers"),
        (Detection("train", np.zeros(4), [["x"] * 4] * 4, np.ones(2)), "covariance .* not numbers"),
    ],
)
def test_non_numeric_detection_fields_are_named_at_the_port(bad, match):
    dut = ObjectFilter([train_spec()], 0.1)
    context = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(context, [bad])
    with pytest.raises(InvalidSensorDataError, match=match) as info:
        step(dut, context)
    assert "ObjectFilter input 'detections': detection 0" in str(info.value)


@pytest.mark.parametrize("period", [True, -1.0, float("nan"), "0.1"])
def test_bad_periods_are_rejected(period):
    with pytest.raises(ValueError, match="ObjectFilter period"):
        ObjectFilter([train_spec()], period)
