"""Arguments of the wrong kind are refused by name, never converted into another meaning.

A string prior ("0.3" would parse as a number), a bool type probability (True
would read as 1) and a bool cell mask passed where flat indices are taken (it
would read as cells 0 and 1) each raise a named error.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import BoxPart, ObjectSpec, ObjectType, OccupancyGrid, VoxelGrid
from drake_belief.dense import DensePoseBelief, box_templates, uniform_pose_prior
from drake_belief.errors import (
    CellOutOfGridError,
    InvalidHypothesesError,
    InvalidParameterError,
    InvalidProbabilityError,
)
from drake_belief.hypotheses import sample_object
from drake_belief.sensor_model import validate_prior, validate_probability_array


@pytest.mark.parametrize("prior", ["0.3", b"0.3", True, None, [0.3], np.array([0.3])])
def test_a_prior_that_is_not_a_number_is_refused(prior):
    with pytest.raises(InvalidProbabilityError, match="prior must be a number"):
        validate_prior(prior)
    with pytest.raises(InvalidProbabilityError):
        OccupancyGrid(VoxelGrid((2, 2, 2), 0.1), prior=prior)


def test_a_numeric_prior_of_any_numeric_type_is_taken():
    for prior in (0.3, np.float32(0.3), np.float64(0.3), np.array(0.3)):
        assert validate_prior(prior) == pytest.approx(0.3)


def test_probability_arrays_of_strings_or_bools_are_refused_by_name():
    with pytest.raises(InvalidProbabilityError, match="array of numbers"):
        validate_probability_array(np.array(["0.5"]), (1,), "probabilities")
    with pytest.raises(InvalidProbabilityError, match="array of numbers"):
        validate_probability_array(np.array([True]), (1,), "probabilities")
    assert validate_probability_array([0.5], (1,), "probabilities").tolist() == [0.5]


def spec():
    one = ObjectType("one", (BoxPart((0.06, 0.04, 0.04)),))
    return ObjectSpec("box", (one, one), (0.5, 0.5))


def test_bool_type_probabilities_are_refused_not_read_as_one_and_zero():
    grid = VoxelGrid((10, 10, 5), 0.02)
    means = np.tile([0.1, 0.1, 0.05, 0.0], (2, 1))
    covariances = np.tile(np.eye(4) * 1e-4, (2, 1, 1))
    rng = np.random.default_rng(0)
    with pytest.raises(InvalidHypothesesError, match="type probabilities"):
        sample_object(spec(), np.array([True, False]), means, covariances, grid, 4, rng)
    with pytest.raises(InvalidHypothesesError, match="means"):
        sample_object(spec(), [0.5, 0.5], means.astype(str), covariances, grid, 4, rng)
    sampled = sample_object(spec(), [1.0, 0.0], means, covariances, grid, 4, rng)  # the numeric twin is taken
    assert sampled is not None


def test_poses_meeting_takes_indices_and_refuses_a_bool_mask():
    shape = (8, 6, 4)
    templates, _ = box_templates([0.1, 0.1, 0.1], 0.05, 2)
    belief = DensePoseBelief(templates, uniform_pose_prior(templates, shape))
    mask = np.zeros(shape, dtype=bool)
    mask[3, 2, 1] = True
    with pytest.raises(InvalidParameterError, match="flatnonzero"):
        belief.poses_meeting(mask.reshape(-1))
    with pytest.raises(CellOutOfGridError, match="outside the grid"):
        belief.poses_meeting(np.array([int(np.prod(shape))]))
    meets = belief.poses_meeting(np.flatnonzero(mask))
    assert meets.any() and not meets.all()
    # Reference: a pose meets the cell iff its template placed at the anchor covers it.
    for k in range(belief.num_orientations):
        cells = belief.template_cells(k)
        for anchor in np.argwhere(np.ones(shape, bool))[::7]:
            covered = any(np.array_equal(anchor + t, [3, 2, 1]) for t in cells)
            assert meets[(k, *anchor)] == covered
