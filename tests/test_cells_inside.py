"""cells_inside and points_within_distance against Drake's point signed distance, point by point."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.tree import ModelInstanceIndex

from drake_belief import VoxelGrid
from drake_belief.systems import cells_inside
from drake_belief.systems.robot_geometry import points_within_distance, robot_geometry_ids
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS, panda_urdf_path


def random_configuration(plant, rng):
    return rng.uniform(plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits())


def reference_min_distance(query_object, ids, points, threshold=0.05):
    """The brute-force reference: Drake's point signed distance at every point, least over the robot.

    Distances above ``threshold`` are left out (inf), which changes no answer
    below it and saves building a result for every geometry at every point.
    """
    id_set = set(ids)
    values = np.full(points.shape[0], np.inf)
    for n, point in enumerate(points):
        for result in query_object.ComputeSignedDistanceToPoint(point, threshold):
            if result.id_G in id_set and result.distance < values[n]:
                values[n] = result.distance
    return values


def test_panda_urdf_is_found_and_parses(panda):
    assert panda_urdf_path().name == "panda_collision.urdf"
    plant, instance = panda.plant, panda.instance
    assert plant.num_positions(instance) == 9
    assert len(robot_geometry_ids(plant, [instance])) > 20


@pytest.mark.parametrize(
    "resolution, origin, seed",
    [(0.03, (-0.9, -0.9, -0.15), 0), (0.03, (-0.91, -0.87, -0.13), 1), (0.02, (-0.9, -0.9, -0.1), 2)],
)
def test_cells_inside_agrees_with_drake_on_every_cell(panda, resolution, origin, seed):
    plant, instance = panda.plant, panda.instance
    ids = robot_geometry_ids(plant, [instance])
    grid = VoxelGrid(np.ceil(np.array([1.8, 1.8, 1.35]) / resolution).astype(int), resolution, origin)
    query_object = panda.query_at(random_configuration(plant, np.random.default_rng(seed)))
    mask = cells_inside(query_object, grid, ids)
    reference = reference_min_distance(query_object, ids, grid.cell_centers().reshape(-1, 3))
    expected = (reference <= -np.sqrt(3.0) / 2.0 * resolution).reshape(grid.shape)
    assert expected.sum() > 50  # the test sees the robot
    np.testing.assert_array_equal(mask, expected)


def test_cells_inside_at_one_centimetre_near_the_hand(panda):
    plant, instance = panda.plant, panda.instance
    ids = robot_geometry_ids(plant, [instance])
    query_object = panda.query_at(PANDA_HOME_POSITIONS)
    hand = plant.GetBodyByName("panda_hand", instance)
    X_WH = plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(panda.context), hand)
    centre = X_WH.translation()
    grid = VoxelGrid((30, 30, 30), 0.01, centre - 0.15 + 0.003)
    mask = cells_inside(query_object, grid, ids)
    reference = reference_min_distance(query_object, ids, grid.cell_centers().reshape(-1, 3))
    expected = (reference <= -np.sqrt(3.0) / 2.0 * 0.01).reshape(grid.shape)
    assert expected.sum() > 50
    np.testing.assert_array_equal(mask, expected)


def test_points_within_distance_agrees_with_drake(panda):
    plant, instance = panda.plant, panda.instance
    ids = robot_geometry_ids(plant, [instance])
    rng = np.random.default_rng(3)
    query_object = panda.query_at(random_configuration(plant, rng))
    points = rng.uniform([-0.9, -0.9, -0.1], [0.9, 0.9, 1.2], size=(3000, 3))
    # Plus points on and near the robot's surface, where the answer is close.
    for result in query_object.ComputeSignedDistanceToPoint(np.array([0.0, 0.0, 0.5]))[:5]:
        X_WG = query_object.GetPoseInWorld(result.id_G)
        surface = X_WG.multiply(result.p_GN)
        points = np.vstack([points, surface + rng.normal(0, 0.01, size=(200, 3))])
    points[7] = np.nan
    reference = reference_min_distance(query_object, ids, np.nan_to_num(points, nan=1e6))
    for margin in (0.0, 0.02):
        within = points_within_distance(query_object, ids, points, margin)
        np.testing.assert_array_equal(within, reference <= margin)
        assert within.sum() > 100 and not within[7]


def test_no_geometry_and_robot_away_from_the_grid(panda):
    plant, instance = panda.plant, panda.instance
    query_object = panda.query_at(np.zeros(9))
    grid = VoxelGrid((5, 5, 5), 0.05, (3.0, 3.0, 3.0))
    assert not cells_inside(query_object, grid, []).any()
    assert not cells_inside(query_object, grid, robot_geometry_ids(plant, [instance])).any()


def test_unknown_model_instance_is_named(panda):
    plant = panda.plant
    with pytest.raises(ValueError, match="robot model instance 42 does not exist"):
        robot_geometry_ids(plant, [ModelInstanceIndex(42)])
