"""Types of mixed part shapes through the whole core: dense templates, pose samples and fusion.

A mug (a cylinder and a handle) that might be a tall bottle (one cylinder):
free space seen where only one of them could be settles the type, with the
sampled hypotheses and with the dense (every-anchor) belief alike.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_belief import (
    BoxPart,
    CapsulePart,
    CylinderPart,
    ObjectSpec,
    ObjectType,
    OccupancyGrid,
    VoxelGrid,
    box_footprint,
    cylinder_footprint,
    fuse,
    sample_object,
    union_footprint,
)
from drake_belief._typed_dense import object_type_templates, typed_dense_belief
from drake_belief.poses import pose_to_matrix

GRID = VoxelGrid((30, 30, 30), 0.01, (-0.15, -0.15, 0.0))

# The object frame at the centre of the base; the mug's handle is a capsule (or a box) beside its body.
MUG = ObjectType(
    "mug",
    (
        CylinderPart(0.04, 0.10, pose_to_matrix([0.0, 0.0, 0.05, 0.0])),
        CapsulePart(0.008, 0.05, pose_to_matrix([0.055, 0.0, 0.05, 0.0])),
    ),
)
MUG_WITH_BOX_HANDLE = ObjectType(
    "mug",
    (
        CylinderPart(0.04, 0.10, pose_to_matrix([0.0, 0.0, 0.05, 0.0])),
        BoxPart((0.02, 0.012, 0.06), pose_to_matrix([0.055, 0.0, 0.05, 0.0])),
    ),
)
BOTTLE = ObjectType("bottle", (CylinderPart(0.035, 0.25, pose_to_matrix([0.0, 0.0, 0.125, 0.0])),))
MEAN = np.array([0.004, -0.003, 0.0, 0.4])
COVARIANCE = np.diag([0.003**2, 0.003**2, 0.001**2, 0.5])


def cell_centres(grid):
    return grid.cell_center(np.stack(np.unravel_index(np.arange(grid.num_cells), grid.shape), axis=1))


def free_space(truth):
    """A grid whose only evidence is free space: above a mug's top (where a bottle would be) for a mug;
    a ring around the bottle's foot (where a mug's handle would be, at any yaw) for a bottle."""
    c = cell_centres(GRID) - MEAN[:3]
    radial = np.hypot(c[:, 0], c[:, 1])
    if truth == "mug":
        free = (c[:, 2] > 0.12) & (radial < 0.05)
    else:
        free = (c[:, 2] < 0.09) & (radial > 0.045) & (radial < 0.085)
    occupancy = OccupancyGrid(GRID, prior=0.5)
    probabilities = np.where(free, 0.05, 0.5).reshape(GRID.shape)
    occupancy.set_probabilities(probabilities, observed=free.reshape(GRID.shape))
    return occupancy


def spec(mug):
    return ObjectSpec("cup", (mug, BOTTLE), (0.5, 0.5), initial_pose=tuple(MEAN), initial_covariance=COVARIANCE)


@pytest.mark.parametrize("mug", [MUG, MUG_WITH_BOX_HANDLE], ids=["capsule handle", "box handle"])
@pytest.mark.parametrize("truth", ["mug", "bottle"])
def test_mug_or_bottle_settles_from_free_space_with_sampled_hypotheses(mug, truth):
    sampled = sample_object(
        spec(mug), [0.5, 0.5], [MEAN, MEAN], [COVARIANCE, COVARIANCE], GRID, 200, np.random.default_rng(3)
    )
    prior = np.bincount(sampled.belief.types, weights=sampled.belief.probabilities, minlength=2)
    np.testing.assert_allclose(prior, [0.5, 0.5])
    posterior = fuse([sampled.belief], free_space(truth))
    result = posterior.objects[0]
    probability = np.bincount(sampled.belief.types, weights=result.probabilities, minlength=2)
    expected = 0 if truth == "mug" else 1
    assert probability[expected] > 0.99, probability


@pytest.mark.parametrize("truth", ["mug", "bottle"])
def test_mug_or_bottle_settles_from_free_space_with_the_dense_belief(truth):
    yaw_bins = 8
    templates, centers, yaws = object_type_templates((MUG, BOTTLE), GRID.resolution, yaw_bins)
    belief = typed_dense_belief(
        templates, centers, yaws, GRID, [0.5, 0.5], [MEAN, MEAN], [COVARIANCE, COVARIANCE], "cup", support_stddevs=5.0
    )
    posterior = fuse([belief], free_space(truth))
    by_type = posterior.objects[0].orientation_probabilities().reshape(2, yaw_bins).sum(axis=1)
    expected = 0 if truth == "mug" else 1
    assert by_type[expected] > 0.99, by_type


def test_mixed_templates_are_the_parts_footprints_at_every_bin():
    """Each (type, yaw) template placed at an anchor holds the cells of the type's parts at that pose, as
    the footprints (cylinder_footprint, box_footprint) compute them."""
    yaw_bins = 6
    types = (MUG_WITH_BOX_HANDLE, BOTTLE)
    templates, centers, yaws = object_type_templates(types, GRID.resolution, yaw_bins)
    anchor = np.array([12, 13, 2])
    for b in range(templates.shape[0]):
        position = GRID.origin + (anchor + 0.5) * GRID.resolution + centers[b]
        X_WO = pose_to_matrix([*position, yaws[b % yaw_bins]])
        expected = []
        for part in types[b // yaw_bins].parts:
            X_WB = X_WO @ part.X_OB
            if isinstance(part, CylinderPart):
                expected.append(cylinder_footprint(GRID, part.radius, part.length, X_WB))
            else:
                expected.append(box_footprint(GRID, part.size, X_WB))
        cells = np.argwhere(templates[b]) + anchor
        found = np.sort(np.ravel_multi_index(cells.T, GRID.shape))
        np.testing.assert_array_equal(found, union_footprint(*expected), err_msg=f"bin {b}")
