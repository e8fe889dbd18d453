"""Known static geometry (a table) in the occupancy filter: its rendered points mark nothing occupied."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, MakeRenderEngineVtk, ProximityProperties, RenderEngineVtkParams
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.perception import PointCloud
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from drake_belief.errors import InvalidParameterError
from drake_belief.systems import (
    MakeDepthCamera,
    OccupancyFilterOptions,
    OccupancyGridFilter,
    VoxelGrid,
    camera_pose_looking_at,
)
from drake_belief.systems.static_geometry import static_geometry_ids

TABLE_SIZE = (0.8, 0.8, 0.1)  # top face at z = 0
INFO = CameraInfo(64, 48, np.pi / 4)
# A grid starting 2 mm above the table top: its bottom layer is where the rendered table lands.
ABOVE = VoxelGrid((20, 20, 8), 0.02, (0.3, -0.2, 0.002))
# A grid reaching 8 cm into the table.
INTO = VoxelGrid((20, 20, 8), 0.02, (0.3, -0.2, -0.08))


def table_diagram(grid: VoxelGrid, static: bool, cloud: np.ndarray | None = None, **options):
    """The table, and the filter fed by a camera looking at it (or by ``cloud``, points seen from above)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    table = plant.AddRigidBody("table", SpatialInertia.SolidBoxWithMass(1.0, *TABLE_SIZE))
    X_WT = RigidTransform([0.5, 0.0, -0.5 * TABLE_SIZE[2]])
    plant.WeldFrames(plant.world_frame(), table.body_frame(), X_WT)
    plant.RegisterCollisionGeometry(table, RigidTransform(), Box(*TABLE_SIZE), "table", ProximityProperties())
    plant.RegisterVisualGeometry(table, RigidTransform(), Box(*TABLE_SIZE), "table", np.array([0.6, 0.4, 0.2, 1.0]))
    plant.Finalize()
    if cloud is not None:
        options = dict(options, point_cloud_origin_W=(0.5, -0.6, 0.5))
    dut = OccupancyGridFilter(
        grid,
        INFO,
        [],
        0.1,
        plant=plant,
        options=OccupancyFilterOptions(max_range=3.0, **options),
        static_geometry=[table] if static else (),
    )
    builder.AddSystem(dut)
    builder.Connect(scene_graph.get_query_output_port(), dut.get_query_object_input_port())
    if cloud is None:
        scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
        X_WC = camera_pose_looking_at((0.5, -0.6, 0.5), (0.5, 0.0, 0.0))
        camera = RgbdSensor(scene_graph.world_frame_id(), X_WC, MakeDepthCamera(INFO, renderer_name="vtk"))
        builder.AddSystem(camera)
        builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
        builder.Connect(camera.depth_image_32F_output_port(), dut.get_depth_image_input_port())
        builder.Connect(camera.body_pose_in_world_output_port(), dut.get_X_WC_input_port())
    else:
        points = PointCloud(cloud.shape[0])
        points.mutable_xyzs()[:] = cloud.T
        source = ConstantValueSource(AbstractValue.Make(points))
        builder.AddSystem(source)
        builder.Connect(source.get_output_port(), dut.get_point_cloud_W_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    dut_context = dut.GetMyMutableContextFromRoot(context)
    dut.CalcForcedUnrestrictedUpdate(dut_context, dut_context.get_mutable_state())
    return plant, table, dut, dut.get_filter_state(dut_context).occupancy


def occupied(grid) -> np.ndarray:
    return grid.observed & (grid.log_odds > 0)


def test_without_the_option_the_rendered_table_top_marks_cells_occupied_and_with_it_none():
    _, _, _, plain = table_diagram(ABOVE, static=False)
    _, _, dut, known = table_diagram(ABOVE, static=True)
    assert occupied(plain)[:, :, 0].sum() > 20  # the table's rendered depth lands a few mm above z = 0
    assert not occupied(known).any()
    # The rays to the table still carve the free space above it.
    free = known.observed & (known.log_odds < 0)
    assert free.sum() >= (plain.observed & (plain.log_odds < 0)).sum() > 500
    assert len(dut.static_geometry_ids) == 1
    assert not known.swept.any()  # no cell of this grid is inside the table


def test_cells_wholly_inside_the_table_are_swept_and_none_occupied():
    _, _, _, known = table_diagram(INTO, static=True)
    centres = INTO.cell_center(np.argwhere(np.ones(INTO.shape, bool))).reshape(*INTO.shape, 3)
    # Reference: the centre's distance below the top face (the table's sides lie outside the grid in x, y)
    # is at least sqrt(3)/2 of a cell.
    inside = -centres[..., 2] >= np.sqrt(3.0) / 2.0 * INTO.resolution
    np.testing.assert_array_equal(known.swept, inside)
    assert inside.any() and not occupied(known).any()
    _, _, _, plain = table_diagram(INTO, static=False)
    assert occupied(plain).any() and not plain.swept.any()


def test_point_cloud_points_on_the_table_mark_nothing_occupied():
    xy = np.stack(np.meshgrid(np.linspace(0.32, 0.68, 10), np.linspace(-0.18, 0.18, 10)), -1).reshape(-1, 2)
    cloud = np.column_stack([xy, np.full(xy.shape[0], 0.004)])  # 4 mm above the top, like the rendered table
    cloud = np.vstack([cloud, [[0.5, 0.0, 0.06]]])  # and one point off the table, 6 cm above it
    _, _, _, plain = table_diagram(ABOVE, static=False, cloud=cloud)
    _, _, _, known = table_diagram(ABOVE, static=True, cloud=cloud)
    assert occupied(plain).sum() > 50
    off_table = ABOVE.point_to_index([0.5, 0.0, 0.06])[0]
    np.testing.assert_array_equal(np.argwhere(occupied(known)), [off_table])  # only the point off the table
    assert (known.observed & (known.log_odds < 0)).sum() >= (plain.observed & (plain.log_odds < 0)).sum()


def test_a_wider_margin_is_an_option_and_bad_static_geometry_is_refused():
    with pytest.raises(InvalidParameterError, match="static_margin must be non-negative"):
        OccupancyFilterOptions(static_margin=-0.01)
    plant, table, _, _ = table_diagram(ABOVE, static=True, static_margin=0.0005)
    assert static_geometry_ids(plant, [table]) == static_geometry_ids(plant, [table.model_instance()])
    with pytest.raises(InvalidParameterError, match=r"static_geometry\[0\] must be a GeometryId"):
        static_geometry_ids(plant, ["table"])
    with pytest.raises(InvalidParameterError, match="model instance 99 does not exist"):
        from pydrake.multibody.tree import ModelInstanceIndex

        static_geometry_ids(plant, [ModelInstanceIndex(99)])
    with pytest.raises(InvalidParameterError, match="no collision geometry"):
        static_geometry_ids(plant, [plant.world_body()])


def test_points_on_static_geometry_equal_drakes_query_at_every_point():
    """The closed-form fast path against points_within_distance (Drake's point query at every point)."""
    from pydrake.geometry import Capsule, Cylinder, HalfSpace, Sphere

    from drake_belief.systems.robot_geometry import points_within_distance
    from drake_belief.systems.static_geometry import StaticGeometry

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    world = plant.world_body()
    shapes = [
        (Box(0.4, 0.3, 0.1), RigidTransform([0.0, 0.0, -0.05])),
        (Sphere(0.05), RigidTransform([0.3, 0.0, 0.1])),
        (Cylinder(0.04, 0.2), RigidTransform([-0.3, 0.1, 0.1])),
        (Capsule(0.03, 0.1), RigidTransform([0.0, 0.3, 0.1])),
        (HalfSpace(), RigidTransform([0.0, 0.0, -0.2])),  # no closed form here: Drake decides
    ]
    for k, (shape, pose) in enumerate(shapes):
        plant.RegisterCollisionGeometry(world, pose, shape, f"static_{k}", ProximityProperties())
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    ids = static_geometry_ids(plant, [world])
    rng = np.random.default_rng(7)
    points = rng.uniform([-0.45, -0.25, -0.25], [0.45, 0.45, 0.2], size=(4000, 3))
    margin = 0.01
    on_top = np.column_stack([rng.uniform(-0.2, 0.2, (50, 2)), np.full(50, margin)])  # at the margin, exactly
    points = np.vstack([points, on_top, [[np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0]]])
    for subset in (ids, ids[:4]):
        static = StaticGeometry(subset, INTO, margin)
        expected = points_within_distance(query_object, subset, points, margin)
        np.testing.assert_array_equal(static.points_on(query_object, points), expected)
        assert 100 < expected.sum() < points.shape[0] - 100
