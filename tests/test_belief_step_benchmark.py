"""benchmarks/belief_step.py's step composes the filter's parts as the filter does (no timing asserted).

One tiny step (a 64x48 image, 4 cm cells, 8 pose samples per type): the
step's grid equals the same inputs integrated by hand (the robot's points
dropped by Drake's own point queries, the image integrated, the motion's cells
marked swept), its robot cells and motion cells equal the queries', and the
fusion was given the step's grid.
"""

from __future__ import annotations

import numpy as np
import pytest
from script_module import load_script

pytest.importorskip("pydrake")

from drake_belief import OccupancyGrid  # noqa: E402
from drake_belief.camera import back_project  # noqa: E402
from drake_belief.systems.robot_geometry import cells_inside, drake_points_within_distance  # noqa: E402
from drake_belief.testing import CAMERA_RANGE  # noqa: E402


@pytest.fixture(scope="module")
def bench():
    return load_script("benchmarks/belief_step.py", "belief_step")


def test_the_step_equals_its_parts_by_hand(bench):
    scene = bench.make_scene(64, 48, 0.04, samples=8, threads=1)
    start = OccupancyGrid(scene.grid, prior=0.5)
    first, _, _ = bench.step(scene, 0, start)
    k = 3
    occupancy, times, found = bench.step(scene, k, first)
    assert set(times) == set(bench.PARTS)
    assert 0.0 < found["casting"] < times["depth integration"]  # timed inside the integration
    assert start.state_id != first.state_id and first.state_id != occupancy.state_id

    # By hand: the robot at the step's end, its points dropped by Drake's queries, the image integrated,
    # the motion's inside cells marked swept.
    qa, qb = scene.interval(k)
    plant, scene_graph = scene.diagram.plant(), scene.diagram.scene_graph()
    context = scene.diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), qb)
    query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    depth = np.array(scene.depth_at(k + 1), dtype=np.float32)
    points = back_project(depth, scene.intrinsics, scene.X_WC)
    finite = np.all(np.isfinite(points), axis=1)
    on_robot = np.zeros(points.shape[0], dtype=bool)
    on_robot[finite] = drake_points_within_distance(query_object, scene.ids, points[finite], bench.ROBOT_MARGIN)
    assert on_robot.any() and np.any(scene.depth_at(k + 1) < scene.depth)  # the Panda is in view
    depth.reshape(-1)[on_robot] = np.nan
    np.testing.assert_array_equal(np.isnan(found["depth"]), np.isnan(depth))

    expected = first.copy()
    expected.integrate_depth_image(depth, scene.intrinsics, scene.X_WC, max_range=CAMERA_RANGE, threads=1)
    swept = scene.query.motion_cells(np.stack([qa, qb])).inside
    expected.mark_swept(swept)
    np.testing.assert_array_equal(found["swept"], swept)
    np.testing.assert_array_equal(occupancy.log_odds, expected.log_odds)
    np.testing.assert_array_equal(occupancy.observed, expected.observed)
    np.testing.assert_array_equal(occupancy.swept, expected.swept)
    np.testing.assert_array_equal(found["robot cells"], cells_inside(query_object, scene.grid, scene.ids))
    assert occupancy.observed.any()

    # The fusion was given this step's grid and robot cells.
    posterior = scene.fusion.EvalPosterior(scene.fusion_context)
    np.testing.assert_array_equal(posterior.observed, occupancy.observed)
    np.testing.assert_array_equal(posterior.robot_cells, found["robot cells"])


def test_the_swing_is_continuous_and_returns(bench):
    scene = bench.make_scene(16, 12, 0.08, samples=4, threads=1)
    for k in range(3 * scene.steps):
        a, b = scene.interval(k)
        np.testing.assert_allclose(scene.interval(k + 1)[0], b)
        assert np.max(np.abs(b - a)) <= np.max(np.abs(bench.Q_END - bench.Q_START)) / scene.steps + 1e-12
    np.testing.assert_allclose(scene.configuration(2 * scene.steps), bench.Q_START)
    np.testing.assert_allclose(scene.configuration(scene.steps), bench.Q_END)


def test_the_step_keeps_the_sample_sets_as_the_stack_does(bench):
    scene = bench.make_scene(64, 48, 0.04, samples=8, threads=1)
    occupancy, _, _ = bench.step(scene, 0, OccupancyGrid(scene.grid, prior=0.5))
    kept = scene.fusion.get_sample_sets(scene.fusion_context)
    assert len(kept) == 1 and kept[0] is not None  # the per-step update stored the step's set
    for k in (1, 2):
        occupancy, _, _ = bench.step(scene, k, occupancy)
        stored = scene.fusion.get_sample_sets(scene.fusion_context)[0]
        assert stored is not None
        # The stored set is the one the step fused (kept or redrawn): the fused hypotheses are its poses.
        posterior = scene.fusion.EvalPosterior(scene.fusion_context)
        np.testing.assert_array_equal(posterior.objects[0].belief.poses, stored.sampled.belief.poses)
