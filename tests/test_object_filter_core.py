"""The core object filter (drake_belief.object_filter): procedural predict / update and the state object.

The expected numbers are worked out by hand in the comments, not computed by the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_belief import BoxPart, Detection, ObjectSpec, ObjectType
from drake_belief.errors import InvalidParameterError
from drake_belief.object_filter import (
    DEFAULT_GATE,
    ObjectFilterState,
    initial_state,
    integrate_detection,
    kalman_update,
    mahalanobis_squared,
    predict,
    update,
)

LOG_2PI = math.log(2.0 * math.pi)


def test_predict_keeps_the_mean_and_adds_q_dt():
    mean = np.array([1.0, 2.0, 3.0, 0.5])
    mean_out, covariance_out = predict(mean, np.eye(4), np.diag([1.0, 2.0, 3.0, 4.0]), 0.5)
    np.testing.assert_array_equal(mean_out, [1.0, 2.0, 3.0, 0.5])
    np.testing.assert_array_equal(covariance_out, np.diag([1.5, 2.0, 2.5, 3.0]))  # 1 + (1, 2, 3, 4) / 2
    assert mean_out is not mean


def test_update_with_equal_prior_and_measurement_covariance_halves_both():
    # P = R = I, z - mu = (2, 0, 0, 0): S = 2I, K = I/2, mu' = (1, 0, 0, 0),
    # P' = (I/2) I (I/2) + (I/2) I (I/2) = I/2; v^T S^-1 v = 4/2 = 2, log det S = 4 log 2.
    mean, covariance, log_likelihood = update(np.zeros(4), np.eye(4), np.array([2.0, 0, 0, 0]), np.eye(4))
    np.testing.assert_allclose(mean, [1.0, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(covariance, 0.5 * np.eye(4), atol=1e-15)
    assert log_likelihood == pytest.approx(-0.5 * (2.0 + 4 * math.log(2.0) + 4 * LOG_2PI), rel=1e-14)


def test_update_with_correlated_prior():
    # xy block P = [[2, 1], [1, 2]], R = I: S = [[3, 1], [1, 3]], S^-1 = [[3, -1], [-1, 3]] / 8,
    # K = P S^-1 = [[5, 1], [1, 5]] / 8; z - mu = (1, 0): mu' = (5/8, 1/8);
    # P' = P - K P = [[2, 1], [1, 2]] - [[11, 7], [7, 11]] / 8 = [[5, 1], [1, 5]] / 8.
    # z and yaw: P = R = 1, no innovation: mean 0, variance 1/2.
    # v^T S^-1 v = 3/8; det S = 8 (xy) * 2 * 2 = 32.
    P = np.eye(4)
    P[:2, :2] = [[2.0, 1.0], [1.0, 2.0]]
    mean, covariance, log_likelihood = update(np.zeros(4), P, np.array([1.0, 0, 0, 0]), np.eye(4))
    np.testing.assert_allclose(mean, [5 / 8, 1 / 8, 0, 0], atol=1e-15)
    expected = np.diag([0.0, 0.0, 0.5, 0.5])
    expected[:2, :2] = np.array([[5.0, 1.0], [1.0, 5.0]]) / 8
    np.testing.assert_allclose(covariance, expected, atol=1e-15)
    assert log_likelihood == pytest.approx(-0.5 * (3 / 8 + math.log(32.0) + 4 * LOG_2PI), rel=1e-14)


def test_update_wraps_the_yaw_innovation_and_the_new_yaw():
    # mu_yaw = pi - 0.1, z_yaw = -pi + 0.1: the wrapped innovation is +0.2 (not -2 pi + 0.2).
    # P_yaw = 3, R_yaw = 1: K = 3/4, new yaw = pi - 0.1 + 0.15 = pi + 0.05 -> wrapped -pi + 0.05.
    P = np.diag([1.0, 1.0, 1.0, 3.0])
    mean, covariance, _ = update(np.array([0, 0, 0, math.pi - 0.1]), P, np.array([0, 0, 0, -math.pi + 0.1]), np.eye(4))
    assert mean[3] == pytest.approx(-math.pi + 0.05, abs=1e-12)
    assert covariance[3, 3] == pytest.approx(0.75, abs=1e-12)  # (1 - 3/4)^2 * 3 + (3/4)^2 * 1


def test_mahalanobis_squared_by_hand():
    # v = (2, 0, 0, 0), S = P + R = 2I: v^T S^-1 v = 2; the yaw wraps: v_yaw = 0.2 for (pi - 0.1, -pi + 0.1).
    assert mahalanobis_squared(np.zeros(4), np.eye(4), np.array([2.0, 0, 0, 0]), np.eye(4)) == pytest.approx(2.0)
    assert mahalanobis_squared(
        np.array([0, 0, 0, math.pi - 0.1]), np.eye(4), np.array([0, 0, 0, -math.pi + 0.1]), np.eye(4)
    ) == pytest.approx(0.04 / 2)


def test_update_rejects_bad_arrays_by_name():
    with pytest.raises(InvalidParameterError, match="measurement_covariance"):
        update(np.zeros(4), np.eye(4), np.zeros(4), np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(InvalidParameterError, match="mean"):
        update(np.zeros(3), np.eye(4), np.zeros(4), np.eye(4))
    with pytest.raises(InvalidParameterError, match="dt"):
        predict(np.zeros(4), np.eye(4), np.eye(4), -1.0)


def test_kalman_update_wraps_the_yaw():
    mean = np.array([0.0, 0.0, 0.0, np.pi - 0.05])
    covariance = np.diag([1.0, 1.0, 1.0, 0.1])
    new_mean, new_covariance, _ = kalman_update(
        mean, covariance, np.array([0, 0, 0, -np.pi + 0.05]), np.diag([1.0, 1.0, 1.0, 0.1])
    )
    # The measurement is 0.1 rad away across the +-pi seam: the mean moves 0.05 across it, not to 0.
    assert abs(abs(new_mean[3]) - np.pi) < 1e-9
    assert new_covariance[3, 3] == pytest.approx(0.05)


def gaussian_log_density(x, mean, covariance):
    """log N(x; mean, covariance), written out (the closed form the filter's Bayes step must match)."""
    difference = np.asarray(x, dtype=float) - mean
    return float(
        -0.5 * (difference @ np.linalg.inv(covariance) @ difference + np.log(np.linalg.det(2.0 * np.pi * covariance)))
    )


def test_kalman_update_log_likelihood_is_the_innovation_density():
    # Diagonal P and R: the density is a product of four 1-D Gaussians of variance P_kk + R_kk.
    P = np.diag([0.04, 0.09, 0.01, 0.5])
    R = np.diag([0.01, 0.02, 0.03, 0.1])
    mean = np.array([0.1, -0.2, 0.3, np.pi - 0.1])
    z = np.array([0.25, -0.1, 0.2, -np.pi + 0.2])  # yaw 0.3 rad away across the seam
    _, _, log_likelihood = kalman_update(mean, P, z, R)
    innovation = np.array([0.15, 0.1, -0.1, 0.3])
    variances = np.diag(P) + np.diag(R)
    expected = float(np.sum(-0.5 * innovation**2 / variances - 0.5 * np.log(2.0 * np.pi * variances)))
    assert log_likelihood == pytest.approx(expected, rel=1e-12)
    # And with a full covariance, against the written-out density.
    A = np.random.default_rng(0).normal(size=(4, 4))
    P_full = A @ A.T + np.eye(4)
    _, _, log_likelihood = kalman_update(mean, P_full, z, R)
    assert log_likelihood == pytest.approx(gaussian_log_density(innovation, 0.0, P_full + R), rel=1e-12)


def spec():
    box = BoxPart((0.1, 0.05, 0.05))
    return ObjectSpec(
        "train",
        (ObjectType("one", (box,)), ObjectType("two", (box, box))),
        (0.25, 0.75),
        initial_pose=(0.0, 0.0, 0.0, 0.0),
        initial_covariance=np.eye(4),
    )


def test_state_integrates_a_detection_as_the_procedural_update_and_a_bayes_step():
    state = initial_state([spec()])
    assert isinstance(state, ObjectFilterState) and state.num_rejected.tolist() == [0]
    detection = Detection("train", np.array([2.0, 0, 0, 0]), np.eye(4), np.array([0.5, 1.0]))
    assert integrate_detection(state, 0, 2, detection)
    # Both types: the hand-computed step above (mu' = (1, 0, 0, 0), P' = I/2), the same likelihood,
    # so the types' posterior is the prior times the type likelihoods: (0.25 * 0.5, 0.75 * 1) / 0.875.
    np.testing.assert_allclose(state.means[0], [[1.0, 0, 0, 0]] * 2, atol=1e-15)
    np.testing.assert_allclose(state.covariances[0], [0.5 * np.eye(4)] * 2, atol=1e-15)
    np.testing.assert_allclose(state.type_probabilities[0], [0.125 / 0.875, 0.75 / 0.875], rtol=1e-14)
    assert state.num_detections.tolist() == [1]
    state.predict(np.eye(4), 0.5)
    np.testing.assert_allclose(state.covariances[0], [np.eye(4)] * 2, atol=1e-15)  # 1/2 + 1/2


def test_the_gate_rejects_a_far_detection_and_counts_it():
    state = initial_state([spec()])
    before = state.copy()
    far = Detection("train", np.array([1000.0, 0, 0, 0]), np.eye(4), np.array([1.0, 1.0]))
    assert not integrate_detection(state, 0, 2, far)
    assert state.num_rejected.tolist() == [1] and state.num_detections.tolist() == [0]
    np.testing.assert_array_equal(state.means, before.means)
    np.testing.assert_array_equal(state.covariances, before.covariances)
    # d^2 = 1000^2 / 2 here; with the gate off it is integrated.
    assert integrate_detection(state, 0, 2, far, gate=math.inf)
    # Just inside the default gate (d^2 = x^2 / 2 with S = 2I): integrated.
    near = Detection("train", np.array([math.sqrt(2 * DEFAULT_GATE) * 0.99, 0, 0, 0]), np.eye(4), np.array([1.0, 1.0]))
    assert integrate_detection(initial_state([spec()]), 0, 2, near)
