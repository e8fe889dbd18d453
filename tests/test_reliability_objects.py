"""Reliability of the object side: weights, names, footprint helpers, detections and gating.

Each test failed before the fix: a silent wrong answer, a bare numpy error, or a missing check.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from drake_belief import (
    BoxPart,
    Detection,
    ObjectBelief,
    ObjectSpec,
    ObjectType,
    OccupancyGrid,
    VoxelGrid,
    box_footprint,
    boxes_footprint,
    fuse,
    segment_footprint,
    union_footprint,
)
from drake_belief.errors import InvalidGeometryError, InvalidHypothesesError, InvalidParameterError
from drake_belief.poses import matrix_to_pose, pose_to_matrix
from drake_belief.systems import BeliefFusion, ObjectFilter
from drake_belief.systems.messages import ObjectBeliefMessage, OccupancyMessage

GRID = VoxelGrid((20, 10, 5), 0.02)


# -- Huge weights normalise ---------------------------------------------------------------
def test_huge_probabilities_normalise_instead_of_overflowing_to_zeros():
    belief = ObjectBelief([[0], [1]], [1e308, 1e308], name="big")
    np.testing.assert_array_equal(belief.probabilities, [0.5, 0.5])
    posterior = fuse([belief], OccupancyGrid(VoxelGrid((4, 1, 1), 1.0), prior=0.3))  # untouched grid
    np.testing.assert_allclose(posterior.objects[0].probabilities, [0.5, 0.5])
    np.testing.assert_allclose(ObjectBelief([[0], [1]], [1e308, 5e307]).probabilities, [2 / 3, 1 / 3])


# -- Duplicate names ------------------------------------------------------------------------
def test_fuse_rejects_two_beliefs_with_the_same_name():
    grid = VoxelGrid((6, 1, 1), 1.0)
    a, b = ObjectBelief([[0], [1]], [1, 1], name="cup"), ObjectBelief([[4], [5]], [1, 1], name="cup")
    with pytest.raises(InvalidParameterError, match=r"two beliefs are named 'cup' \(beliefs\[0\] and beliefs\[1\]\)"):
        fuse([a, b], OccupancyGrid(grid, prior=0.3))
    # Unnamed beliefs are told apart by index, as before.
    fuse([ObjectBelief([[0]], [1]), ObjectBelief([[4]], [1])], OccupancyGrid(grid, prior=0.3))


# -- Footprint helpers ----------------------------------------------------------------------
def test_union_footprint_rejects_non_integer_and_negative_cells():
    with pytest.raises(InvalidGeometryError, match="1.7"):
        union_footprint([1.7, 2.2])
    with pytest.raises(InvalidGeometryError, match="-5"):
        union_footprint([-5])
    with pytest.raises(InvalidGeometryError, match="integer"):
        union_footprint([np.nan])
    np.testing.assert_array_equal(union_footprint([2.0, 1.0], [3]), [1, 2, 3])  # integral floats are cells


def test_segment_footprint_is_bounded_by_the_grid_not_by_the_length():
    grid = VoxelGrid((10, 1, 1), 1.0)
    start = time.perf_counter()
    np.testing.assert_array_equal(segment_footprint(grid, 0, 10**12), np.arange(10))
    np.testing.assert_array_equal(segment_footprint(grid, -(10**12), 2 * 10**12 + 3), np.arange(10))
    assert segment_footprint(grid, 10**12, 5).size == 0
    assert time.perf_counter() - start < 5.0  # (a guard against the 7 TiB allocation, not a timing test)
    with pytest.raises(InvalidGeometryError, match="length"):
        segment_footprint(grid, 0, 2.5)
    with pytest.raises(InvalidGeometryError, match="start"):
        segment_footprint(grid, math.inf, 2)


# -- Detections, type probabilities, BoxPart poses -------------------------------
CAR = (0.06, 0.04, 0.04)


def train_spec():
    return ObjectSpec(
        "train",
        (ObjectType("one", (BoxPart(CAR),)), ObjectType("two", (BoxPart(CAR),))),
        (0.5, 0.5),
        initial_pose=(0.2, 0.1, 0.05, 0.0),
        initial_covariance=np.eye(4) * 1e-4,
    )


def fusion_outputs(belief):
    dut = BeliefFusion([train_spec()], GRID, num_samples=8)
    context = dut.CreateDefaultContext()
    dut.get_object_belief_input_port().FixValue(context, belief)
    dut.get_occupancy_input_port().FixValue(
        context, OccupancyMessage(OccupancyGrid(GRID, prior=0.3), np.zeros(GRID.shape, dtype=bool))
    )
    return dut.get_object_posterior_output_port().Eval(context)


def belief_message(type_probabilities=(0.5, 0.5), covariance=None):
    covariance = np.eye(4) * 1e-4 if covariance is None else covariance
    return ObjectBeliefMessage(
        (train_spec(),),
        [np.asarray(type_probabilities, dtype=float)],
        [np.tile([0.2, 0.1, 0.05, 0.0], (2, 1))],
        [np.stack([covariance, covariance])],
        np.ones(1, dtype=np.int64),
    )


def test_a_non_positive_definite_covariance_is_named_not_a_bare_linalg_error():
    with pytest.raises(InvalidHypothesesError, match="pose covariance of type 'one' of object 'train'"):
        fusion_outputs(belief_message(covariance=np.diag([1e-4, 1e-4, -1e-4, 1e-4])))
    # At the filter's detections port as well.
    dut = ObjectFilter([train_spec()], 0.1)
    context = dut.CreateDefaultContext()
    dut.get_detections_input_port().FixValue(
        context, [Detection("train", np.zeros(4), np.diag([1.0, 1.0, 0.0, 1.0]), np.ones(2))]
    )
    with pytest.raises(ValueError, match="covariance that is not a symmetric positive-definite"):
        dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())


def test_type_probabilities_all_zero_are_named():
    with pytest.raises(InvalidHypothesesError, match=r"type probabilities of object 'train'.*\[0.0, 0.0\]"):
        fusion_outputs(belief_message(type_probabilities=(0.0, 0.0)))


def test_box_part_rejects_a_scaled_matrix_by_name():
    with pytest.raises(InvalidGeometryError, match="BoxPart.X_OB"):
        BoxPart(CAR, np.diag([2.0, 2.0, 2.0, 1.0]))
    with pytest.raises(InvalidGeometryError, match="BoxPart.size"):
        BoxPart((0.1, -0.1, 0.1))


class FakeTransform:
    """Anything with GetAsMatrix4() is taken as a pose (the core never imports pydrake)."""

    def __init__(self, matrix):
        self._matrix = np.asarray(matrix)

    def GetAsMatrix4(self):
        return self._matrix


def test_the_core_takes_objects_with_get_as_matrix4_as_poses():
    X = pose_to_matrix([0.1, 0.1, 0.05, 0.4])
    part = BoxPart(CAR, FakeTransform(X))
    np.testing.assert_array_equal(part.X_OB, X)
    np.testing.assert_array_equal(box_footprint(GRID, CAR, FakeTransform(X)), box_footprint(GRID, CAR, X))
    np.testing.assert_array_equal(
        boxes_footprint(GRID, [CAR], [FakeTransform(np.eye(4))], FakeTransform(X)), box_footprint(GRID, CAR, X)
    )
    np.testing.assert_allclose(matrix_to_pose(FakeTransform(X)), [0.1, 0.1, 0.05, 0.4])
    with pytest.raises(InvalidGeometryError, match="BoxPart.X_OB"):
        BoxPart(CAR, FakeTransform(np.diag([1.0, 3.0, 1.0, 1.0])))


def test_box_part_accepts_a_pydrake_rigid_transform():
    X = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.01, 0.02, 0.0])
    part = BoxPart(CAR, X)
    np.testing.assert_array_equal(part.X_OB, X.GetAsMatrix4())
    assert not part.X_OB.flags.writeable


# -- Gating ---------------------------------------------------------------------------------
def test_a_far_detection_is_gated_counted_and_logged_once(caplog):
    dut = ObjectFilter([train_spec()], 0.1)
    context = dut.CreateDefaultContext()
    far = Detection("train", np.array([1000.0, 0.1, 0.05, 0.0]), np.eye(4) * 1e-4, np.ones(2))
    near = Detection("train", np.array([0.2, 0.1, 0.05, 0.0]), np.eye(4) * 1e-4, np.ones(2))
    with caplog.at_level(logging.WARNING, logger="drake_belief.systems.object_filter"):
        for detections in ([far], [near, far]):
            dut.get_detections_input_port().FixValue(context, detections)
            dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    filter_state = dut.get_filter_state(context)
    assert filter_state.num_rejected.tolist() == [2] and filter_state.num_detections.tolist() == [1]
    np.testing.assert_allclose(dut.get_object_belief_output_port().Eval(context).means[0][:, 0], 0.2, atol=1e-3)
    warnings = [r for r in caplog.records if "gate" in r.getMessage()]
    assert len(warnings) == 1 and "'train'" in warnings[0].getMessage()
    with pytest.raises(ValueError, match="gate"):
        ObjectFilter([train_spec()], 0.1, gate=0.0)
    assert ObjectFilter([train_spec()], 0.1, gate=math.inf).gate == math.inf
