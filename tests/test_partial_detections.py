"""Detections of some pose components (Detection.observed) and types with a rotational symmetry about z.

The partial Kalman step is checked against slow references: the full four-component update with a huge
variance on the components not observed (the limit), a Gaussian density written out, and a Bayesian posterior
on a grid of yaws; the gate's chi-square tails against scipy.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import ImageLabel16I
from scipy import special, stats

from drake_belief import BoxPart, Detection, ObjectSpec, ObjectType
from drake_belief.errors import InvalidParameterError, InvalidSensorDataError
from drake_belief.object_filter import (
    DEFAULT_GATE,
    chi_square_log_survival,
    detection_log_fit,
    gate_log_tail,
    initial_state,
    integrate_detection,
    mahalanobis_squared,
    update,
    wrap_period,
)
from drake_belief.objects import POSE_COMPONENTS, observed_components, observed_mask, yaw_period
from drake_belief.systems import ObjectFilter, SimulatedObjectDetector
from drake_belief.systems.sensors import DetectableObject

POSITION = ("x", "y", "z")
BOX = (BoxPart((0.1, 0.1, 0.1)),)


TWO_TYPES = (ObjectType("a", BOX), ObjectType("b", BOX))
PRIOR = np.diag([1.0, 1.0, 1.0, 3.0])


def spec(types=TWO_TYPES, covariance=PRIOR, yaw=0.7):
    return ObjectSpec("obj", types, (0.5,) * len(types), (0.0, 0.0, 0.0, yaw), covariance)


def random_covariance(rng, size=4):
    a = rng.normal(size=(size, size))
    return a @ a.T + 0.3 * np.eye(size)


# -- the new fields ------------------------------------------------------------------------------------
def test_observed_is_stored_as_names_in_pose_order():
    pose, likelihoods = np.zeros(4), np.ones(1)
    assert Detection("o", pose, np.eye(4), likelihoods).observed == POSE_COMPONENTS
    assert Detection("o", pose, np.eye(3), likelihoods, observed=("z", "x", "y")).observed == POSITION
    assert Detection("o", pose, np.eye(1), likelihoods, observed="yaw").observed == ("yaw",)
    mask = (True, False, True, False)
    assert Detection("o", pose, np.eye(2), likelihoods, observed=mask).observed == ("x", "z")  # type: ignore[arg-type]
    assert observed_components(np.array([False, True, True, True])) == ("y", "z", "yaw")
    np.testing.assert_array_equal(observed_mask(POSITION), [True, True, True, False])


@pytest.mark.parametrize(
    "observed, match",
    [
        (("x", "roll"), r"unknown components \['roll'\]"),
        (("x", "x"), "names a component twice"),
        ((), "observes no component"),
        ((False,) * 4, "observes no component"),
        ((True, True, True), "must have 4 entries"),
        (("x", True), "names from"),
        (5, "names from .* got 5"),
    ],
)
def test_bad_observed_is_named(observed, match):
    with pytest.raises(InvalidSensorDataError, match=match):
        Detection("o", np.zeros(4), np.eye(4), np.ones(1), observed=observed)


def test_symmetry_values_and_errors():
    assert ObjectType("a", BOX).symmetry == 1
    assert ObjectType("a", BOX, symmetry=np.int64(4)).symmetry == 4
    assert type(ObjectType("a", BOX, symmetry=np.int64(4)).symmetry) is int
    assert ObjectType("a", BOX, symmetry="continuous").symmetry == "continuous"
    assert (
        yaw_period(1) == 2 * math.pi
        and yaw_period(4) == pytest.approx(math.pi / 2)
        and yaw_period("continuous") is None
    )
    for bad in (0, -2, True, 2.0, "round", None):
        with pytest.raises(InvalidParameterError, match=f"ObjectType 'a': symmetry must be .* got {bad!r}"):
            ObjectType("a", BOX, symmetry=bad)  # type: ignore[arg-type]


# -- position-only detections ---------------------------------------------------------------------------
def test_eight_position_only_detections_leave_the_yaw_exactly_and_converge_in_position():
    state = initial_state([spec()])
    truth = np.array([0.3, -0.2, 0.1])
    rng = np.random.default_rng(0)
    for _ in range(8):
        measured = truth + rng.normal(0.0, 0.01, 3)
        detection = Detection("obj", np.array([*measured, np.nan]), 1e-4 * np.eye(3), np.ones(2), observed=POSITION)
        assert integrate_detection(state, 0, 2, detection)
    for t in range(2):
        assert state.means[0, t, 3] == 0.7  # exactly where it was
        assert state.covariances[0, t, 3, 3] == 3.0
        np.testing.assert_array_equal(state.covariances[0, t, 3, :3], 0.0)
        # Information adds up: 1 / (1 / 1 + 8 / 1e-4) per axis.
        np.testing.assert_allclose(np.diag(state.covariances[0, t])[:3], 1.0 / (1.0 + 8e4), rtol=1e-12)
        np.testing.assert_allclose(state.means[0, t, :3], truth, atol=0.01)
    assert state.num_detections[0] == 8
    np.testing.assert_allclose(state.type_probabilities[0], [0.5, 0.5])
    # What the issue saw: a made-up yaw 0 with sigma 3 rad shrinks the yaw variance toward the made-up value.
    invented = initial_state([spec()])
    for _ in range(8):
        covariance = np.diag([1e-4, 1e-4, 1e-4, 9.0])
        assert integrate_detection(invented, 0, 2, Detection("obj", np.array([*truth, 0.0]), covariance, np.ones(2)))
    assert invented.covariances[0, 0, 3, 3] < 1.0


@pytest.mark.parametrize("observed", [c for n in range(1, 5) for c in itertools.combinations(POSE_COMPONENTS, n)])
def test_partial_update_is_the_limit_of_the_full_update_with_a_huge_variance_where_not_observed(observed):
    rng = np.random.default_rng(len(observed) * 7 + sum(map(len, observed)))
    mask = observed_mask(observed)
    mean = np.array([0.1, -0.2, 0.3, 0.4])
    P = random_covariance(rng)
    R = random_covariance(rng, int(mask.sum())) * 0.5
    measurement = mean + rng.normal(0.0, 0.3, 4)
    new_mean, new_covariance, log_likelihood = update(mean, P, measurement, R, observed=observed)
    # The 4x4 form of the same covariance: the observed block read, the rest ignored (NaN).
    R4 = np.full((4, 4), np.nan)
    R4[np.ix_(mask, mask)] = R
    pose = np.where(mask, measurement, np.nan)
    again = update(mean, P, pose, R4, observed=observed)
    np.testing.assert_array_equal(again[0], new_mean)
    np.testing.assert_array_equal(again[1], new_covariance)
    # Reference: the full update with variance 1e10 on the components not observed (error about 1e-10).
    huge = np.diag(np.where(mask, 0.0, 1e10))
    R_full = huge.copy()
    R_full[np.ix_(mask, mask)] = R
    reference_mean, reference_covariance, _ = update(mean, P, np.where(mask, measurement, 0.0), R_full)
    np.testing.assert_allclose(new_mean, reference_mean, atol=1e-8)
    np.testing.assert_allclose(new_covariance, reference_covariance, atol=1e-8)
    # The log-likelihood is the marginal density of the observed components.
    innovation = (measurement - mean)[mask]
    S = P[np.ix_(mask, mask)] + R
    assert log_likelihood == pytest.approx(stats.multivariate_normal(np.zeros(mask.sum()), S).logpdf(innovation))
    assert mahalanobis_squared(mean, P, pose, R, observed=observed) == pytest.approx(
        innovation @ np.linalg.solve(S, innovation)
    )


def test_unobserved_yaw_moves_only_through_its_correlation():
    P = np.diag([1.0, 1.0, 1.0, 2.0])
    P[0, 3] = P[3, 0] = 0.5
    new_mean, new_covariance, _ = update(np.zeros(4), P, [1.0, 0.0, 0.0, np.nan], np.eye(3), observed=POSITION)
    # K_yaw = P_yaw,x / (P_xx + R_xx) = 0.25: the yaw mean moves by 0.25, its variance drops by 0.5 * 0.25.
    assert new_mean[3] == pytest.approx(0.25)
    assert new_covariance[3, 3] == pytest.approx(2.0 - 0.125)


# -- symmetric types -------------------------------------------------------------------------------------
def test_k_fold_yaw_innovations_wrap_modulo_two_pi_over_k():
    mean, P, R = np.array([0, 0, 0, 0.3]), np.diag([1.0, 1.0, 1.0, 0.04]), np.diag([1.0, 1.0, 1.0, 0.01])
    base = update(mean, P, [0, 0, 0, 0.35], R, symmetry=4)
    for j in (-3, -1, 1, 2, 5):
        turned = update(mean, P, [0, 0, 0, wrap_period(0.35 + j * math.pi / 2, 2 * math.pi)], R, symmetry=4)
        np.testing.assert_allclose(turned[0], base[0], atol=1e-12)
        np.testing.assert_allclose(turned[1], base[1], atol=1e-15)
        assert turned[2] == pytest.approx(base[2], abs=1e-12)
    # Without the symmetry a quarter turn is 0.05 + pi / 2 away.
    quarter = [0, 0, 0, 0.35 + math.pi / 2]
    assert mahalanobis_squared(mean, P, quarter, R, symmetry=4) == pytest.approx(0.05**2 / 0.05)
    assert mahalanobis_squared(mean, P, quarter, R) == pytest.approx((0.05 + math.pi / 2) ** 2 / 0.05)
    assert wrap_period(math.pi / 4, math.pi / 2) == pytest.approx(-math.pi / 4)  # [-p / 2, p / 2)


def test_k_fold_update_matches_the_bayesian_posterior_on_a_yaw_grid():
    # Prior N(0.3, 0.1^2) on the yaw; a 3-fold detector reports one of the three equivalent yaws with noise 0.1:
    # p(z | yaw) = sum_j N(z; yaw + 2 pi j / 3, 0.1^2). The grid posterior's mean and variance are the Kalman ones
    # (the other modes lie 2 pi / 3 away, 20 standard deviations).
    prior_mean, prior_var, noise_var = 0.3, 0.01, 0.01
    z = wrap_period(0.42 + 2 * math.pi / 3, 2 * math.pi)
    grid = np.linspace(-math.pi, math.pi, 400001)
    likelihood = sum(
        np.exp(-0.5 * (wrap_period_array(z - grid - 2 * math.pi * j / 3)) ** 2 / noise_var) for j in range(3)
    )
    posterior = np.exp(-0.5 * (grid - prior_mean) ** 2 / prior_var) * likelihood
    posterior /= posterior.sum()
    grid_mean = float((grid * posterior).sum())
    grid_var = float(((grid - grid_mean) ** 2 * posterior).sum())
    P, R = np.diag([1.0, 1.0, 1.0, prior_var]), np.diag([1.0, 1.0, 1.0, noise_var])
    new_mean, new_covariance, _ = update(np.array([0, 0, 0, prior_mean]), P, [0, 0, 0, z], R, symmetry=3)
    assert new_mean[3] == pytest.approx(grid_mean, abs=1e-7)
    assert new_covariance[3, 3] == pytest.approx(grid_var, rel=1e-5)


def wrap_period_array(angles):
    return np.angle(np.exp(1j * angles))


def test_continuous_symmetry_ignores_the_yaw_even_through_correlations():
    rng = np.random.default_rng(3)
    P = random_covariance(rng)  # with yaw-position correlations
    mean = np.array([0.1, 0.2, 0.3, -1.0])
    R = random_covariance(rng) * 0.1
    new_mean, new_covariance, log_likelihood = update(mean, P, [0.2, 0.1, 0.4, 2.5], R, symmetry="continuous")
    assert new_mean[3] == mean[3] and new_covariance[3, 3] == P[3, 3]
    # Position as a position-only step on the same prior gives it; the result is still a covariance.
    position = update(mean, P, [0.2, 0.1, 0.4, np.nan], R[:3, :3], observed=POSITION)
    np.testing.assert_allclose(new_mean[:3], position[0][:3], atol=1e-14)
    np.testing.assert_allclose(new_covariance[:3, :3], position[1][:3, :3], atol=1e-14)
    assert log_likelihood == pytest.approx(position[2])
    assert np.linalg.eigvalsh(new_covariance).min() > 0
    # A yaw-only detection tells a continuous type nothing.
    unchanged = update(mean, P, [np.nan, np.nan, np.nan, 0.0], [[0.01]], observed="yaw", symmetry="continuous")
    np.testing.assert_array_equal(unchanged[0], mean)
    np.testing.assert_array_equal(unchanged[1], P)
    assert unchanged[2] == 0.0


def test_yaw_is_no_type_evidence_between_a_symmetric_type_and_an_asymmetric_one():
    mug, bottle = ObjectType("mug", BOX), ObjectType("bottle", BOX, symmetry="continuous")
    state = initial_state([spec((mug, bottle), np.diag([0.01, 0.01, 0.01, 0.01]), yaw=0.2)])
    detection = Detection("obj", np.array([0.0, 0.0, 0.0, 0.2]), np.diag([0.01, 0.01, 0.01, 0.01]), np.ones(2))
    assert integrate_detection(state, 0, 2, detection, symmetries=(1, "continuous"))
    np.testing.assert_allclose(state.type_probabilities[0], [0.5, 0.5], atol=1e-15)
    assert state.covariances[0, 0, 3, 3] == pytest.approx(0.005) and state.covariances[0, 1, 3, 3] == 0.01
    # Position still tells the types apart (here only the type likelihoods do).
    detection = Detection("obj", np.array([0.0, 0.0, 0.0, 3.0]), np.diag([0.01] * 4), np.array([0.2, 0.8]))
    assert integrate_detection(state, 0, 2, detection, gate=math.inf, symmetries=(1, "continuous"))
    np.testing.assert_allclose(state.type_probabilities[0], [0.2, 0.8])


def test_bad_symmetries_and_observed_arguments_are_named():
    state = initial_state([spec()])
    detection = Detection("obj", np.zeros(4), np.eye(4), np.ones(2))
    for symmetries, match in (((1,), "2 entries"), ((1, 0), r"symmetries\[1\] must be"), ("continuous", "sequence")):
        with pytest.raises(InvalidParameterError, match=match):
            integrate_detection(state, 0, 2, detection, symmetries=symmetries)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="observed has unknown"):
        update(np.zeros(4), np.eye(4), np.zeros(4), np.eye(4), observed=("roll",))
    with pytest.raises(InvalidParameterError, match="symmetric positive-definite 3x3"):
        update(np.zeros(4), np.eye(4), np.zeros(4), np.eye(2), observed=POSITION)
    with pytest.raises(InvalidParameterError, match="finite where observed"):
        update(np.zeros(4), np.eye(4), [np.nan, 0, 0, 0], np.eye(3), observed=POSITION)
    with pytest.raises(InvalidParameterError, match="symmetry must be"):
        update(np.zeros(4), np.eye(4), np.zeros(4), np.eye(4), symmetry=0)
    bad = [
        (Detection("obj", np.zeros(4), np.eye(2), np.ones(2), observed=POSITION), "3x3 of its observed"),
        (Detection("obj", np.array([0, 0, np.nan, 0]), np.eye(3), np.ones(2), observed=POSITION), "finite where"),
        (Detection("obj", np.zeros(4), np.diag([1, 1, 1, -1.0]), np.ones(2)), "4x4 of its observed"),
    ]
    before = state.copy()
    for detection, match in bad:
        with pytest.raises(InvalidSensorDataError, match=match):
            integrate_detection(state, 0, 2, detection)
    np.testing.assert_array_equal(state.means, before.means)
    # A 4x4 with NaN where not observed is fine for a position-only detection.
    R4 = np.full((4, 4), np.nan)
    R4[:3, :3] = np.eye(3)
    assert integrate_detection(state, 0, 2, Detection("obj", np.zeros(4), R4, np.ones(2), observed=POSITION))


# -- the gate ------------------------------------------------------------------------------------------
def test_chi_square_log_survival_matches_scipy():
    for dof in (1, 2, 3, 4):
        for x in (1e-6, 0.01, 0.5, 3.0, 18.0, 100.0, 1300.0):
            assert chi_square_log_survival(x, dof) == pytest.approx(stats.chi2.logsf(x, dof), rel=1e-9, abs=1e-12)
    # Beyond where scipy's logsf underflows (odd dof): P(chi2_1 > x) = 2 Phi(-sqrt x), chi2_3 adds sqrt(2x/pi) e^(-x/2).
    for x in (1500.0, 5000.0, 1e6):
        one = math.log(2.0) + special.log_ndtr(-math.sqrt(x))
        assert chi_square_log_survival(x, 1) == pytest.approx(one, rel=1e-10)
        three = np.logaddexp(one, 0.5 * math.log(2.0 * x / math.pi) - 0.5 * x)
        assert chi_square_log_survival(x, 3) == pytest.approx(three, rel=1e-10)
        assert chi_square_log_survival(x, 4) == pytest.approx(-0.5 * x + math.log1p(0.5 * x), rel=1e-12)
    assert chi_square_log_survival(3.0, 0) == 0.0 and chi_square_log_survival(math.inf, 3) == -math.inf
    assert gate_log_tail(DEFAULT_GATE) == pytest.approx(math.log(0.001), rel=1e-8)
    with pytest.raises(InvalidParameterError, match="dof must be"):
        chi_square_log_survival(1.0, 5)


@pytest.mark.parametrize("observed", [POSITION, ("x", "y"), ("x",), POSE_COMPONENTS])
def test_the_gate_uses_the_quantile_of_the_components_compared(observed):
    # P = R = I / 2: S = I, so the squared distance of an x offset d is d^2.
    threshold = stats.chi2.isf(0.001, len(observed))
    for factor, accepted in ((0.99, True), (1.01, False)):
        state = initial_state([spec(covariance=0.5 * np.eye(4), yaw=0.0)])
        pose = np.array([math.sqrt(threshold * factor), 0.0, 0.0, 0.0])
        detection = Detection("obj", pose, 0.5 * np.eye(len(observed)), np.ones(2), observed=observed)
        fit = detection_log_fit(state, 0, 2, detection)
        assert fit == pytest.approx(stats.chi2.logsf(threshold * factor, len(observed)), rel=1e-9)
        assert integrate_detection(state, 0, 2, detection) is accepted
        assert state.num_rejected[0] == (0 if accepted else 1)
    # Position-only at 17 (inside a 4-component gate of 18.47, outside the 3-component one of 16.27): rejected.
    state = initial_state([spec(covariance=0.5 * np.eye(4), yaw=0.0)])
    far = Detection("obj", np.array([math.sqrt(17.0), 0, 0, np.nan]), 0.5 * np.eye(3), np.ones(2), observed=POSITION)
    assert not integrate_detection(state, 0, 2, far)


def test_a_continuous_type_is_gated_on_position_only():
    bottle = ObjectType("bottle", BOX, symmetry="continuous")
    state = initial_state([spec((bottle,), 0.5 * np.eye(4), yaw=0.0)])
    # Position distance 15 (inside the 3-dof gate), yaw pi away: the yaw is not compared.
    detection = Detection("obj", np.array([math.sqrt(15.0), 0, 0, math.pi - 0.01]), 0.5 * np.eye(4), np.ones(1))
    assert integrate_detection(state, 0, 1, detection, symmetries=("continuous",))
    mug = initial_state([spec((ObjectType("mug", BOX),), 0.5 * np.eye(4), 0.0)])
    assert not integrate_detection(mug, 0, 1, detection)  # the yaw counts for a type without symmetry


# -- the systems -----------------------------------------------------------------------------------------
def label_image(label, count, width=8, height=6):
    image = ImageLabel16I(width, height)
    image.mutable_data[:] = 0
    image.mutable_data.reshape(-1)[:count] = label
    return image


def test_position_only_simulated_detector_through_the_object_filter():
    plant = MultibodyPlant(0.0)
    box = plant.AddRigidBody("box", SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.1, 0.1, 0.1)))
    plant.Finalize()
    objects = [DetectableObject("box", box, type_likelihoods=(0.5, 0.5))]
    full = SimulatedObjectDetector(plant, objects, 0.1, seed=5, min_pixels=5)
    detector_spec = ObjectSpec(
        "box",
        (ObjectType("small", BOX), ObjectType("round", BOX, symmetry="continuous")),
        (0.5, 0.5),
        (0.45, 0.05, 0.05, -1.0),
        np.diag([0.05**2, 0.05**2, 0.01**2, 0.5]),
    )
    builder = DiagramBuilder()
    detector = builder.AddSystem(SimulatedObjectDetector(plant, objects, 0.1, seed=5, min_pixels=5, observed=POSITION))
    object_filter = builder.AddSystem(ObjectFilter([detector_spec], 0.1, process_noise=(1e-3, 1e-3, 1e-3, 0.0)))
    builder.Connect(detector.get_detections_output_port(), object_filter.get_detections_input_port())
    builder.ExportInput(detector.get_label_image_input_port(), "label_image")
    builder.ExportInput(detector.get_body_poses_input_port(), "body_poses")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    poses = [RigidTransform()] * plant.num_bodies()
    poses[int(box.index())] = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.5, 0.0, 0.05])
    diagram.get_input_port(0).FixValue(context, label_image(int(box.index()), 5))
    diagram.get_input_port(1).FixValue(context, poses)
    simulator.AdvanceTo(2.0)
    detections = detector.get_detections_output_port().Eval(detector.GetMyContextFromRoot(context))
    (detection,) = detections
    assert detection.observed == POSITION and np.isnan(detection.pose[3])
    np.testing.assert_allclose(detection.covariance, np.diag([0.005] * 3) ** 2)
    # The observed components are those of a full detector with the same seed.
    full_context = full.CreateDefaultContext()
    full.get_input_port(0).FixValue(full_context, label_image(int(box.index()), 5))
    full.get_input_port(1).FixValue(full_context, poses)
    for _ in range(detector.detector_state(detector.GetMyContextFromRoot(context)).step):
        full.CalcForcedUnrestrictedUpdate(full_context, full_context.get_mutable_state())
    np.testing.assert_array_equal(full.get_output_port(0).Eval(full_context)[0].pose[:3], detection.pose[:3])
    state = object_filter.get_filter_state(object_filter.GetMyContextFromRoot(context))
    assert state.num_detections[0] >= 19 and state.num_rejected[0] == 0
    for t in range(2):
        assert state.means[0, t, 3] == -1.0 and state.covariances[0, t, 3, 3] == 0.5  # yaw untouched
        np.testing.assert_allclose(state.means[0, t, :3], [0.5, 0.0, 0.05], atol=0.004)
    np.testing.assert_allclose(state.type_probabilities[0], [0.5, 0.5])
    assert detector.observed == POSITION
    with pytest.raises(InvalidParameterError, match="SimulatedObjectDetector observed has unknown"):
        SimulatedObjectDetector(plant, objects, 0.1, observed=("x", "pitch"))


def test_object_filter_port_names_a_bad_partial_detection():
    object_filter = ObjectFilter([spec()], 0.1)
    context = object_filter.CreateDefaultContext()
    good = Detection("obj", np.array([0.1, 0, 0, np.nan]), 0.01 * np.eye(3), np.ones(2), observed=POSITION, time=0.1)
    bad = Detection("obj", np.zeros(4), np.eye(2), np.ones(2), observed=POSITION)
    object_filter.get_input_port(0).FixValue(context, [good, bad])
    with pytest.raises(InvalidSensorDataError, match=r"input 'detections': detection 1 .*3x3 of its observed"):
        object_filter.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    # Nearest neighbour among same-time position-only reports: the nearer one is integrated.
    far = Detection("obj", np.array([3.0, 0, 0, np.nan]), 0.01 * np.eye(3), np.ones(2), observed=POSITION, time=0.1)
    object_filter.get_input_port(0).FixValue(context, [far, good])
    object_filter.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    state = object_filter.get_filter_state(context)
    assert state.num_detections[0] == 1 and state.num_rejected[0] == 1
    assert state.means[0, 0, 0] == pytest.approx(0.1, abs=0.01)
