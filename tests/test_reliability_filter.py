"""Reliability of the object filter, the poses and the fused results' arguments.

Each test failed before its fix: a covariance that is not positive definite
accepted, a state changed by a rejected call, a plain numpy or Python error
where a named one is due, an index printed as another number, a wrapped angle
outside its range, weights normalised to zeros.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from drake_belief import BoxPart, Detection, ObjectBelief, ObjectSpec, ObjectType, OccupancyGrid, VoxelGrid, fuse
from drake_belief.belief import entropy
from drake_belief.errors import (
    CellOutOfGridError,
    DrakeBeliefError,
    FootprintOutOfGridError,
    InvalidHypothesesError,
    InvalidParameterError,
    InvalidProbabilityError,
    InvalidSensorDataError,
    InvalidTypeError,
)
from drake_belief.fusion import footprint_overlaps, hypothesis_log_scores
from drake_belief.object_filter import (
    ObjectFilterState,
    initial_state,
    integrate_detection,
    mahalanobis_squared,
    predict,
    update,
)
from drake_belief.poses import circular_mean_pose, mean_poses, wrap_angle
from drake_belief.voxel_grid import check_flat_indices

UINT64_MAX = 2**64 - 1


def two_type_spec(name="train", prior=(0.25, 0.75)):
    box = BoxPart((0.1, 0.05, 0.05))
    return ObjectSpec(
        name,
        (ObjectType("one", (box,)), ObjectType("two", (box, box))),
        prior,
        initial_pose=(0.0, 0.0, 0.0, 0.0),
        initial_covariance=np.eye(4),
    )


def fields(state: ObjectFilterState) -> list[np.ndarray]:
    return [
        np.array(a, copy=True)
        for a in (
            state.type_probabilities,
            state.means,
            state.covariances,
            state.num_detections,
            state.last_detection_time,
            state.num_rejected,
        )
    ]


def assert_same_state(state: ObjectFilterState, before: list[np.ndarray]) -> None:
    for now, then in zip(fields(state), before):
        np.testing.assert_array_equal(now, then)


def good_detection(**changes):
    values = dict(
        object_name="train", pose=np.array([0.1, 0.0, 0.0, 0.2]), covariance=np.eye(4), type_likelihoods=[0.5, 1.0]
    )
    values.update(changes)
    return Detection(**values)


# -- The procedural API: covariances and noises --------------------------------------------------------
def test_update_rejects_a_covariance_that_is_not_positive_definite():
    # Before: -0.5 I gave S = 0.5 I and a "posterior" covariance of -I.
    with pytest.raises(InvalidParameterError, match=r"covariance must be symmetric positive definite.*-0\.5"):
        update(np.zeros(4), -0.5 * np.eye(4), np.ones(4), np.eye(4))
    indefinite = np.diag([1.0, 1.0, 1.0, -1e-3])
    with pytest.raises(InvalidParameterError, match="covariance"):
        update(np.zeros(4), indefinite, np.ones(4), np.eye(4))
    asymmetric = np.eye(4)
    asymmetric[0, 1] = 0.5
    with pytest.raises(InvalidParameterError, match="covariance"):
        update(np.zeros(4), asymmetric, np.ones(4), np.eye(4))


def test_update_with_a_singular_covariance_is_a_named_error_not_a_linalg_error():
    # Before: -I with R = I made S = 0 and numpy raised LinAlgError("Singular matrix").
    for singular in (-np.eye(4), np.zeros((4, 4)), np.diag([1.0, 1.0, 1.0, 0.0])):
        with pytest.raises(InvalidParameterError, match="positive definite") as caught:
            update(np.zeros(4), singular, np.ones(4), np.eye(4))
        assert not isinstance(caught.value, np.linalg.LinAlgError)
    with pytest.raises(InvalidParameterError, match="measurement_covariance"):
        update(np.zeros(4), np.eye(4), np.ones(4), np.zeros((4, 4)))
    with pytest.raises(InvalidParameterError, match="covariance"):
        mahalanobis_squared(np.zeros(4), -np.eye(4), np.ones(4), np.eye(4))


def test_update_refuses_values_of_the_wrong_kind():
    with pytest.raises(InvalidParameterError, match="mean must be real numbers"):
        update([True, False, True, False], np.eye(4), np.ones(4), np.eye(4))
    with pytest.raises(InvalidParameterError, match="measurement must be real numbers"):
        update(np.zeros(4), np.eye(4), ["0", "0", "0", "0"], np.eye(4))
    with pytest.raises(InvalidParameterError, match="measurement"):
        update(np.zeros(4), np.eye(4), [0, 0, 0, math.nan], np.eye(4))


def test_predict_rejects_negative_process_noise_and_accepts_zero():
    # Before: predict with Q = -5 I returned a covariance of -4 I.
    with pytest.raises(InvalidParameterError, match="process_noise_covariance must be positive semi-definite"):
        predict(np.zeros(4), np.eye(4), -5.0 * np.eye(4))
    with pytest.raises(InvalidParameterError, match="covariance"):
        predict(np.zeros(4), -np.eye(4), np.eye(4))
    with pytest.raises(InvalidParameterError, match="dt"):
        predict(np.zeros(4), np.eye(4), np.eye(4), True)
    _, covariance = predict(np.zeros(4), np.eye(4), np.zeros((4, 4)), 3.0)  # a static object: no noise
    np.testing.assert_array_equal(covariance, np.eye(4))
    _, covariance = predict(np.zeros(4), np.eye(4), np.diag([0.0, 1.0, 0.0, 2.0]), 0.5)  # semi-definite
    np.testing.assert_array_equal(covariance, np.diag([1.0, 1.5, 1.0, 2.0]))


# -- ObjectFilterState: a rejected call changes nothing ----------------------------------------------
@pytest.mark.parametrize(
    "noise, dt",
    [
        (np.eye(4), -10.0),  # before: covariances became -9 I
        (np.full((4, 4), math.nan), 1.0),
        (np.ones(4), 1.0),  # shape (4,): before, broadcast into every row
        (-np.eye(4), 1.0),
        (np.eye(4), math.inf),
        (np.eye(4), math.nan),
        (np.eye(4), True),
        (np.eye(4), "1"),
        (np.triu(np.ones((4, 4))), 1.0),  # not symmetric
        (np.eye(4, dtype=bool), 1.0),
    ],
)
def test_state_predict_rejects_bad_noise_or_dt_and_leaves_the_state(noise, dt):
    state = initial_state([two_type_spec()])
    before = fields(state)
    with pytest.raises(InvalidParameterError):
        state.predict(noise, dt)
    assert_same_state(state, before)


def bad_integrations():
    good = good_detection()
    return [
        ((0, 2, good_detection(pose=np.array([0.0, math.nan, 0.0, 0.0]))), {}, InvalidSensorDataError, "pose"),
        ((0, 2, good_detection(pose=np.zeros(3))), {}, InvalidSensorDataError, "pose"),
        ((0, 2, good_detection(type_likelihoods=[1.0])), {}, InvalidSensorDataError, "needs 2"),  # was broadcast
        ((0, 2, good_detection(type_likelihoods=[1.0, 1.0, 1.0])), {}, InvalidSensorDataError, "needs 2"),
        ((0, 2, good_detection(type_likelihoods=[0.0, 0.0])), {}, InvalidSensorDataError, "all zero"),
        ((0, 2, good_detection(type_likelihoods=[-1.0, 2.0])), {}, InvalidSensorDataError, "non-negative"),
        ((0, 2, good_detection(type_likelihoods=[True, False])), {}, InvalidSensorDataError, "real numbers"),
        ((0, 2, good_detection(covariance=-np.eye(4))), {}, InvalidSensorDataError, "positive-definite"),
        ((0, 2, good_detection(covariance=np.zeros((4, 4)))), {}, InvalidSensorDataError, "positive-definite"),
        ((0, 2, good_detection(time=math.nan)), {}, InvalidSensorDataError, "time"),
        ((0, 2, good_detection(time=True)), {}, InvalidSensorDataError, "time"),
        ((0, 2, "detection"), {}, InvalidTypeError, "Detection"),
        ((0, 2, good), {"gate": math.nan}, InvalidParameterError, "gate"),  # before: let everything through
        ((0, 2, good), {"gate": 0.0}, InvalidParameterError, "gate"),
        ((0, 2, good), {"gate": -1.0}, InvalidParameterError, "gate"),
        ((0, 2, good), {"gate": True}, InvalidParameterError, "gate"),
        ((5, 2, good), {}, InvalidParameterError, "object_index"),  # before: IndexError
        ((-1, 2, good), {}, InvalidParameterError, "object_index"),  # before: the last object, silently
        ((0.0, 2, good), {}, InvalidParameterError, "object_index"),
        ((True, 2, good), {}, InvalidParameterError, "object_index"),
        ((np.uint64(UINT64_MAX), 2, good), {}, InvalidParameterError, str(UINT64_MAX)),
        ((0, 3, good), {}, InvalidParameterError, "num_types"),
        ((0, 0, good), {}, InvalidParameterError, "num_types"),
        ((0, 2.0, good), {}, InvalidParameterError, "num_types"),
        ((0, True, good), {}, InvalidParameterError, "num_types"),
    ]


@pytest.mark.parametrize("args, keywords, error, match", bad_integrations())
def test_state_integrate_rejects_bad_input_and_leaves_the_state(args, keywords, error, match):
    state = initial_state([two_type_spec()])
    before = fields(state)
    with pytest.raises(error, match=match):
        state.integrate(*args, **keywords)
    assert_same_state(state, before)
    # And the state still integrates a good detection exactly as a fresh one does.
    fresh = initial_state([two_type_spec()])
    assert state.integrate(0, 2, good_detection()) and fresh.integrate(0, 2, good_detection())
    for a, b in zip(fields(state), fields(fresh)):
        np.testing.assert_array_equal(a, b)


def test_integrate_rejects_a_state_whose_gaussian_is_not_positive_definite():
    state = initial_state([two_type_spec()])
    state.covariances[0, 1] = -np.eye(4)
    before = fields(state)
    with pytest.raises(InvalidParameterError, match="object 0, type 1"):
        integrate_detection(state, 0, 2, good_detection())
    assert_same_state(state, before)  # type 0 was not updated either
    with pytest.raises(InvalidTypeError, match="ObjectFilterState"):
        integrate_detection("state", 0, 2, good_detection())  # type: ignore[arg-type]


def test_state_constructor_names_mismatched_shapes():
    with pytest.raises(InvalidParameterError, match="means must have shape"):
        ObjectFilterState(np.ones((2, 1)), np.zeros((2, 2, 4)), np.zeros((2, 1, 4, 4)), np.zeros(2, int), np.zeros(2))
    with pytest.raises(InvalidParameterError, match="num_detections must be integer counts"):
        ObjectFilterState(np.ones((1, 1)), np.zeros((1, 1, 4)), np.zeros((1, 1, 4, 4)), np.zeros(1), np.zeros(1))


def test_initial_state_normalises_huge_priors_instead_of_overflowing_to_zeros():
    # Before: prior / prior.sum() with a sum of inf gave type probabilities (0, 0).
    state = initial_state([two_type_spec(prior=(1e308, 1e308))])
    np.testing.assert_array_equal(state.type_probabilities[0], [0.5, 0.5])
    state = initial_state([two_type_spec(prior=(1e308, 5e307))])
    np.testing.assert_allclose(state.type_probabilities[0], [2 / 3, 1 / 3], rtol=1e-15)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(st.floats(-5, 5), min_size=4, max_size=4),
            st.floats(1e-6, 1e3),
            st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2).filter(lambda v: max(v) > 0),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_integrated_detections_keep_every_covariance_positive_definite(steps):
    # Any valid sequence of detections (gating off) leaves symmetric positive-definite covariances and
    # type probabilities that sum to 1 (the checks a later call makes hold for the filter's own output).
    state = initial_state([two_type_spec()])
    for pose, variance, likelihoods in steps:
        detection = good_detection(pose=np.array(pose), covariance=variance * np.eye(4), type_likelihoods=likelihoods)
        assert state.integrate(0, 2, detection, gate=math.inf)
        state.predict(np.diag([0.0, 1e-3, 0.0, 1e-2]), 0.1)
    for t in range(2):
        np.linalg.cholesky(state.covariances[0, t])
        np.testing.assert_array_equal(state.covariances[0, t], state.covariances[0, t].T)
    assert state.type_probabilities[0].sum() == pytest.approx(1.0, abs=1e-12)


def test_object_filter_system_rejects_process_noise_of_the_wrong_kind():
    from drake_belief.systems import ObjectFilter

    with pytest.raises(InvalidParameterError, match="process_noise"):
        ObjectFilter([two_type_spec()], 0.1, process_noise=(True, True, True, True))
    with pytest.raises(InvalidParameterError, match="process_noise"):
        ObjectFilter([two_type_spec()], 0.1, process_noise=("0.1", "0.1", "0.1", "0.1"))


# -- wrap_angle -------------------------------------------------------------------------------------------
TWO_PI = Fraction(2.0 * math.pi)


def assert_wrapped(angle: float) -> None:
    wrapped = float(wrap_angle(angle))
    assert -math.pi <= wrapped < math.pi, (angle, wrapped)
    # Exactly a multiple of the float 2 pi away (the remainder is exact, no rounding of the angle).
    turns = (Fraction(angle) - Fraction(wrapped)) / TWO_PI
    assert turns.denominator == 1, (angle, wrapped, turns)
    if -math.pi <= angle < math.pi:
        assert wrapped == angle
    assert float(wrap_angle(wrapped)) == wrapped  # idempotent
    # The array path (numpy) gives the scalar path's (Python float) value bit for bit.
    assert wrap_angle(np.array([angle, angle]))[1] == wrapped
    assert float(wrap_angle(np.array(angle))) == wrapped  # a 0-d array takes the array path


PI = math.pi
EDGES = [
    PI,
    -PI,
    np.nextafter(PI, 0.0),
    np.nextafter(PI, 4.0),
    np.nextafter(-PI, -4.0),  # before: wrapped to +pi, outside [-pi, pi)
    np.nextafter(-PI, 0.0),
    PI * (1 + 2**-52),
    PI * (1 - 2**-53),
    -PI * (1 + 2**-52),
    -PI * (1 - 2**-53),
    2 * PI,
    -2 * PI,
    1e300,
    -1e300,
    np.finfo(np.float64).max,
    -np.finfo(np.float64).max,
    5e-324,
    -5e-324,
    -1e-300,  # before: rounded to 0 by the "+ pi"
    0.0,
    -0.0,
]


@pytest.mark.parametrize("angle", EDGES + [k * PI for k in range(-41, 42, 2)] + [k * PI for k in (1e6 + 1, 1e15 + 1)])
def test_wrap_angle_edges_land_in_the_range_exactly(angle):
    assert_wrapped(float(angle))


@settings(max_examples=400, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
@example(float(np.nextafter(-PI, -4.0)))
@example(3 * PI)
@example(-3 * PI)
def test_wrap_angle_of_any_finite_float_is_in_range_and_congruent(angle):
    assert_wrapped(angle)


def test_wrap_angle_arrays_and_bad_values():
    values = np.array([[PI, -PI], [float(np.nextafter(-PI, -4.0)), 7.0]])
    wrapped = wrap_angle(values)
    assert wrapped.shape == (2, 2) and wrapped.dtype == np.float64
    assert np.all((wrapped >= -PI) & (wrapped < PI))
    assert float(wrap_angle(np.float32(PI))) < PI  # a float32 pi (above the float64 pi) wraps too
    for bad in (math.nan, math.inf, [0.0, -math.inf]):
        with pytest.raises(InvalidParameterError, match="finite"):
            wrap_angle(bad)
    with pytest.raises(InvalidParameterError, match="real numbers"):
        wrap_angle("pi")


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.floats(-PI, PI, exclude_max=True), min_size=1, max_size=8),
    st.lists(st.integers(-1000, 1000), min_size=8, max_size=8),
)
def test_circular_mean_is_unchanged_by_whole_turns_and_lies_in_range(yaws, turns):
    poses = np.zeros((len(yaws), 4))
    poses[:, 3] = yaws
    weights = np.full(len(yaws), 1.0 / len(yaws))
    shifted = poses.copy()
    shifted[:, 3] += 2 * PI * np.array(turns[: len(yaws)])
    mean, mean_shifted = circular_mean_pose(poses, weights)[3], circular_mean_pose(shifted, weights)[3]
    assert -PI <= mean < PI and -PI <= mean_shifted < PI
    resultant = np.hypot(np.sin(yaws).mean(), np.cos(yaws).mean())
    if resultant > 1e-6:  # a defined mean direction
        assert abs(math.remainder(mean - mean_shifted, 2 * PI)) < 1e-6 / resultant


def test_circular_mean_across_the_cut_stays_at_minus_pi():
    yaws = [float(np.nextafter(PI, 0.0)), float(np.nextafter(-PI, 0.0))]
    mean = circular_mean_pose([[0, 0, 0, yaws[0]], [0, 0, 0, yaws[1]]], [0.5, 0.5])[3]
    assert -PI <= mean < PI and abs(math.remainder(mean - PI, 2 * PI)) < 1e-12


# -- Named errors of the fused result and of fuse ----------------------------------------------------------
def two_object_posterior():
    grid = VoxelGrid((6, 1, 1), 1.0)
    a = ObjectBelief([[0], [1]], [1, 1], name="a")
    b = ObjectBelief([[3], [4]], [1, 1], name="b")
    return fuse([a, b], OccupancyGrid(grid, prior=0.3)), a, grid


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda p: p.overlap(5), InvalidParameterError, "object index 5 is out of range for 2"),  # was IndexError
        (lambda p: p.joint(0, "a"), InvalidParameterError, "object index 'a'"),  # was IndexError
        (lambda p: p.joint(0, 1.0), InvalidParameterError, "object index 1.0"),
        (lambda p: p.is_dense(True), InvalidParameterError, "object index True"),
        (lambda p: p.hypothesis_probabilities(-1), InvalidParameterError, "object index -1"),
        (lambda p: p.type_cell_sums(np.uint64(UINT64_MAX)), InvalidParameterError, str(UINT64_MAX)),
        (lambda p: p.index_of("zz"), InvalidParameterError, "no object named 'zz'"),  # was KeyError
        (lambda p: p.index_of(0), InvalidTypeError, "must be a str"),
        (lambda p: p.type_overlap(0, 2.5), InvalidParameterError, "num_types"),  # was truncated to 2
        (lambda p: p.type_overlap(0, True), InvalidParameterError, "num_types"),  # was 1
    ],
)
def test_posterior_methods_raise_named_errors(call, error, match):
    posterior, _, _ = two_object_posterior()
    with pytest.raises(error, match=match) as caught:
        call(posterior)
    assert isinstance(caught.value, DrakeBeliefError)
    assert posterior.index_of("b") == 1 and posterior.type_overlap(0, 3).shape == (3, 6, 1, 1)


def test_fuse_names_bad_arguments():
    _, belief, grid = two_object_posterior()
    occupancy = OccupancyGrid(grid, prior=0.3)
    with pytest.raises(InvalidTypeError, match="occupancy must be an OccupancyGrid"):
        fuse([belief], "occ")  # type: ignore[arg-type]  # was AttributeError
    with pytest.raises(InvalidTypeError, match=r"pass one belief as \[belief\]"):
        fuse(belief, occupancy)  # type: ignore[arg-type]  # was TypeError
    with pytest.raises(InvalidTypeError, match="beliefs must be a sequence"):
        fuse(3, occupancy)  # type: ignore[arg-type]
    with pytest.raises(InvalidTypeError, match="rng must be"):
        fuse([belief], occupancy, rng="abc")  # type: ignore[arg-type]  # was numpy's TypeError
    with pytest.raises(InvalidTypeError, match="rng must be"):
        fuse([belief], occupancy, rng=True)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="rng seed must be non-negative"):
        fuse([belief], occupancy, rng=-1)
    with pytest.raises(InvalidParameterError, match="on_inconsistent"):
        fuse([belief], occupancy, on_inconsistent=["raise"])  # type: ignore[arg-type]
    with pytest.raises(InvalidTypeError, match="belief must be an ObjectBelief"):
        hypothesis_log_scores("belief", occupancy)  # type: ignore[arg-type]
    with pytest.raises(InvalidTypeError, match="occupancy must be an OccupancyGrid"):
        hypothesis_log_scores(belief, grid)  # type: ignore[arg-type]
    with pytest.raises(InvalidTypeError, match="belief_b must be an ObjectBelief"):
        footprint_overlaps(belief, 3)  # type: ignore[arg-type]
    for rng in (None, 7, np.random.default_rng(7), np.random.SeedSequence(7), np.random.PCG64(7)):
        fuse([belief], occupancy, rng=rng)


# -- ObjectBelief: indices as given, counts and probabilities of the right kind -----------------------------
def test_uint64_indices_are_named_as_given_not_as_negative_numbers():
    # Before: a cast to int64 first made 2**64 - 1 "negative cell index -1".
    with pytest.raises(FootprintOutOfGridError, match=str(UINT64_MAX)) as caught:
        ObjectBelief([np.array([UINT64_MAX], dtype=np.uint64)], [1.0])
    assert "-1" not in str(caught.value)
    with pytest.raises(FootprintOutOfGridError, match=str(UINT64_MAX)):
        ObjectBelief.from_flat(np.array([UINT64_MAX], dtype=np.uint64), [0, 1], [1.0])
    with pytest.raises(InvalidHypothesesError, match=str(UINT64_MAX)):
        ObjectBelief([[0]], [1.0], types=np.array([UINT64_MAX], dtype=np.uint64))
    grid = VoxelGrid((4, 1, 1), 1.0)
    with pytest.raises(CellOutOfGridError, match=str(UINT64_MAX)) as caught:
        check_flat_indices(grid, np.array([1, UINT64_MAX], dtype=np.uint64))
    assert "-1" not in str(caught.value)
    with pytest.raises(CellOutOfGridError, match=str(UINT64_MAX)):
        grid.flat_index(np.array([[0, 0, UINT64_MAX]], dtype=np.uint64))
    np.testing.assert_array_equal(check_flat_indices(grid, np.array([3, 1], dtype=np.uint64)), [3, 1])


def test_object_belief_methods_raise_named_errors():
    belief = ObjectBelief([[0], [1, 2]], [1, 3], name="cup")
    for bad in (1.0, True, 2, -3, "0"):
        with pytest.raises(InvalidParameterError, match="hypothesis"):  # was IndexError / TypeError or a wrong slice
            belief.footprint(bad)  # type: ignore[arg-type]
    np.testing.assert_array_equal(belief.footprint(-1), [1, 2])
    np.testing.assert_array_equal(belief.footprint(np.int64(0)), [0])
    with pytest.raises(InvalidTypeError, match="grid must be a VoxelGrid"):
        belief.check_grid("grid")  # type: ignore[arg-type]  # was AttributeError
    with pytest.raises(InvalidTypeError, match="footprints must be a sequence"):
        ObjectBelief(5, [1.0])  # type: ignore[arg-type]
    with pytest.raises(InvalidTypeError, match="labels must be a sequence"):
        ObjectBelief([[0]], [1.0], labels=5)  # type: ignore[arg-type]
    with pytest.raises(InvalidHypothesesError, match="poses must be numbers"):
        ObjectBelief([[0]], [1.0], poses=[["x"]])
    with pytest.raises(InvalidHypothesesError, match="types must be non-negative"):
        ObjectBelief([[0], [1]], [1.0, 1.0], types=[0, -1])  # was a bincount ValueError at fusion
    with pytest.raises(InvalidHypothesesError, match="footprint_offsets must be integers"):
        ObjectBelief.from_flat([0, 1], [0.0, 1.5, 2.0], [1.0, 1.0])  # was truncated to (0, 1, 2)


@pytest.mark.parametrize("probabilities", [[True, False], ["0.5", "0.5"], [1 + 0j, 1.0], [[0.5], [0.5, 0.1]]])
def test_probabilities_of_the_wrong_kind_are_refused(probabilities):
    # Before: bools read as (1, 0), strings parsed, complex numbers cast with a warning.
    with pytest.raises(InvalidHypothesesError, match="real numbers"):
        ObjectBelief([[0], [1]], probabilities)


def test_entropy_checks_its_probabilities():
    assert entropy([0.5, 0.5]) == pytest.approx(math.log(2.0))
    with pytest.raises(InvalidProbabilityError):
        entropy([0.5, math.nan])  # before: NaN was dropped silently
    with pytest.raises(InvalidProbabilityError):
        entropy([-0.5, 1.5])
    with pytest.raises(InvalidProbabilityError, match="real numbers"):
        entropy(["a"])


def test_circular_means_check_their_arguments_and_normalise_huge_weights():
    poses = np.array([[1.0, 0.0, 0.0, 0.5], [3.0, 0.0, 0.0, 0.5]])
    # Before: weights whose sum overflows gave an infinite or NaN mean.
    np.testing.assert_allclose(circular_mean_pose(poses, [1e308, 1e308]), [2.0, 0.0, 0.0, 0.5], rtol=1e-15)
    np.testing.assert_allclose(circular_mean_pose(poses, [2.0, 2.0]), [2.0, 0.0, 0.0, 0.5], rtol=1e-15)
    overall, per_type = mean_poses(poses, [0, 0], [1e308, 1e308], np.zeros((1, 4)))
    np.testing.assert_allclose(overall, [2.0, 0.0, 0.0, 0.5], rtol=1e-15)
    np.testing.assert_allclose(per_type[0], [2.0, 0.0, 0.0, 0.5], rtol=1e-15)
    for bad_weights in ([1.0], [1.0, math.nan], [1.0, -1.0], [0.0, 0.0], [True, False]):
        with pytest.raises(InvalidParameterError, match="weights"):
            circular_mean_pose(poses, bad_weights)
    with pytest.raises(InvalidParameterError, match="poses"):
        circular_mean_pose(np.zeros((2, 3)), [0.5, 0.5])  # before: reshaped into other poses
    with pytest.raises(InvalidParameterError, match="types must be 2 integers"):
        mean_poses(poses, [0.0, 1.0], [0.5, 0.5], np.zeros((2, 4)))


def test_object_filter_system_names_the_port_for_likelihoods_the_core_refuses_and_keeps_its_state():
    from drake_belief.systems import ObjectFilter

    dut = ObjectFilter([two_type_spec()], 0.1, process_noise=(0, 0, 0, 0))
    context = dut.CreateDefaultContext()
    before = fields(dut.get_filter_state(context))
    detections = [good_detection(), good_detection(type_likelihoods=[True, False])]
    dut.get_detections_input_port().FixValue(context, detections)
    with pytest.raises(InvalidSensorDataError, match=r"input 'detections': detection 1: .*real numbers"):
        dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    assert_same_state(dut.get_filter_state(context), before)  # detection 0 was not kept either
