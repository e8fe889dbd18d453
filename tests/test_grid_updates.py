"""The grid as the one owner of updates: copy-on-write snapshots, sparse in-place scans, hit, miss and contact cells,
RigidTransform poses, and a core without import cycles."""

from __future__ import annotations

import ast
import copy
import gc
import importlib
import pickle
import subprocess
import sys
import weakref
from pathlib import Path

import numpy as np
import pytest
from integration_reference import octomap_update

from drake_belief import (
    CellOutOfGridError,
    InvalidGridError,
    InvalidParameterError,
    InvalidProbabilityError,
    InvalidSensorDataError,
    ObjectBelief,
    OccupancyGrid,
    PinholeIntrinsics,
    VoxelGrid,
    back_project,
    fuse,
)
from drake_belief._validation import validate_rigid_transform

CORE = Path(__file__).resolve().parents[1] / "drake_belief"
POINT = np.array([[0.85, 0.15, 0.15]])
SENSOR = np.array([0.05, 0.15, 0.15])


def scanned_grid() -> OccupancyGrid:
    occupancy = OccupancyGrid(VoxelGrid((10, 3, 3), 0.1), prior=0.4)
    occupancy.integrate_points(POINT, SENSOR)
    return occupancy


# -- copy-on-write -----------------------------------------------------------------------------------------


def test_a_scan_with_no_other_holder_updates_the_arrays_in_place():
    occupancy = scanned_grid()
    log_odds = weakref.ref(occupancy.log_odds)
    observed = weakref.ref(occupancy.observed)
    occupancy.integrate_points(POINT, SENSOR)
    assert log_odds() is occupancy.log_odds and observed() is occupancy.observed  # no new arrays
    assert not occupancy.log_odds.flags.writeable and not occupancy.observed.flags.writeable


@pytest.mark.parametrize("holder", ["copy", "copy.copy", "deepcopy", "pickle", "array read earlier"])
def test_nothing_held_elsewhere_sees_a_later_update(holder):
    occupancy = scanned_grid()
    if holder == "copy":
        held = occupancy.copy()
    elif holder == "copy.copy":
        held = copy.copy(occupancy)
    elif holder == "deepcopy":
        held = copy.deepcopy(occupancy)
    elif holder == "pickle":
        held = pickle.loads(pickle.dumps(occupancy))
        assert not held.log_odds.flags.writeable
    else:
        held = None
    arrays = (occupancy.log_odds, occupancy.observed, occupancy.swept)
    expected = [array.copy() for array in arrays]
    occupancy.integrate_points(np.array([[0.55, 0.25, 0.05]]), SENSOR)
    occupancy.integrate_hits([0, 1, 2])
    occupancy.integrate_misses(np.array([5, 6]))
    occupancy.mark_swept(np.ones(occupancy.grid.shape, dtype=bool))
    for array, before in zip(arrays, expected):
        np.testing.assert_array_equal(array, before)
    if held is not None:
        for array, before in zip((held.log_odds, held.observed, held.swept), expected):
            np.testing.assert_array_equal(array, before)
        # and the other way round: updating the copy leaves the original as it is
        now = occupancy.log_odds.copy()
        held.integrate_hits(np.arange(held.grid.num_cells))
        np.testing.assert_array_equal(occupancy.log_odds, now)
    assert occupancy.swept.all() and occupancy.observed[0, 0, 0]


def test_copy_costs_nothing_per_cell_and_a_dropped_copy_frees_the_grid_to_write_in_place():
    occupancy = scanned_grid()
    snapshot = occupancy.copy()
    assert np.shares_memory(snapshot.log_odds, occupancy.log_odds)
    occupancy.integrate_points(POINT, SENSOR)  # copies once (the snapshot holds the arrays)
    assert not np.shares_memory(snapshot.log_odds, occupancy.log_odds)
    del snapshot
    gc.collect()
    log_odds = weakref.ref(occupancy.log_odds)
    occupancy.integrate_points(POINT, SENSOR)
    assert log_odds() is occupancy.log_odds


def test_a_posterior_never_sees_a_later_scan():
    occupancy = OccupancyGrid(VoxelGrid((10, 3, 3), 0.1), prior=0.4)
    belief = ObjectBelief([np.array([8]), np.array([17])], [0.5, 0.5], name="box")
    posterior = fuse([belief], occupancy)  # its cell posteriors are computed later, from fuse's snapshot
    expected = fuse([belief], OccupancyGrid(occupancy.grid, prior=0.4)).occupancy
    occupancy.integrate_points(POINT, SENSOR)
    occupancy.integrate_hits(np.arange(occupancy.grid.num_cells))
    np.testing.assert_array_equal(posterior.occupancy, expected)
    assert not np.array_equal(fuse([belief], occupancy).occupancy, expected)  # the grid did change


def test_a_cloned_drake_context_never_sees_a_later_update():
    pytest.importorskip("pydrake")
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.perception import PointCloud

    from drake_belief.systems import OccupancyFilterOptions, OccupancyGridFilter

    plant = MultibodyPlant(0.0)
    plant.Finalize()
    grid = VoxelGrid((10, 3, 3), 0.1)
    dut = OccupancyGridFilter(
        grid, None, [], 0.1, plant=plant, options=OccupancyFilterOptions(point_cloud_origin_W=SENSOR)
    )
    context = dut.CreateDefaultContext()
    cloud = PointCloud(1)
    cloud.mutable_xyzs()[:] = POINT.T
    dut.get_point_cloud_W_input_port().FixValue(context, cloud)
    dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    message = dut.get_occupancy_output_port().Eval(context)
    clone = context.Clone()
    held = message.occupancy.log_odds.copy()
    for _ in range(3):
        dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    np.testing.assert_array_equal(dut.get_filter_state(clone).log_odds, held)
    np.testing.assert_array_equal(message.occupancy.log_odds, held)
    assert not np.array_equal(dut.get_filter_state(context).log_odds, held)  # the updates did happen


# -- hit and miss cells: the one clamp-and-update ----------------------------------------------------------


@pytest.mark.parametrize("method", ["integrate_hits", "integrate_misses"])
def test_hit_and_miss_cells_follow_octomaps_update(method):
    rng = np.random.default_rng(3)
    occupancy = OccupancyGrid(VoxelGrid((6, 5, 4), 0.1), prior=0.3)
    start = rng.choice([-np.inf, -2.5, -2.0, -1.0, 0.0, 1.0, 3.5, 3.6, np.inf], size=occupancy.grid.shape)
    occupancy.set_log_odds(start.astype(np.float32), observed=np.zeros(occupancy.grid.shape, dtype=bool))
    cells = rng.choice(occupancy.grid.num_cells, size=50)  # with repeats: each cell once
    model = occupancy.sensor_model
    update = model.hit_log_odds if method == "integrate_hits" else model.miss_log_odds
    expected = np.array(occupancy.log_odds).reshape(-1)
    for cell in np.unique(cells):
        expected[cell] = octomap_update(expected[cell], update, model)
    count = getattr(occupancy, method)(cells)
    assert count == len(np.unique(cells))
    np.testing.assert_array_equal(occupancy.log_odds.reshape(-1), expected)
    np.testing.assert_array_equal(np.flatnonzero(occupancy.observed), np.unique(cells))
    mask = np.zeros(occupancy.grid.shape, dtype=bool)
    mask.reshape(-1)[[1, 2]] = True
    assert getattr(occupancy, method)(mask) == 2


def test_bad_hit_cells_change_nothing():
    occupancy = scanned_grid()
    before = occupancy.log_odds.copy()
    with pytest.raises(CellOutOfGridError, match="90"):
        occupancy.integrate_hits([3, 90])
    with pytest.raises(InvalidParameterError, match="float64"):
        occupancy.integrate_misses([1.5])
    with pytest.raises(InvalidParameterError, match="shape"):
        occupancy.integrate_hits(np.zeros((2, 2), dtype=bool))
    np.testing.assert_array_equal(occupancy.log_odds, before)


# -- contacts: a hit, then out of the swept mask ---------------------------------------------------------------


def contact_reference(occupancy: OccupancyGrid, cells) -> dict[str, np.ndarray]:
    """The contact rule done by hand, cell by cell: OctoMap's hit update, then the cell is no longer swept."""
    model = occupancy.sensor_model
    log_odds = np.array(occupancy.log_odds).reshape(-1)
    observed = np.array(occupancy.observed).reshape(-1)
    swept = np.array(occupancy.swept).reshape(-1)
    touched = np.flatnonzero(cells) if np.asarray(cells).dtype == bool else sorted(set(int(c) for c in cells))
    for cell in touched:
        log_odds[cell] = octomap_update(log_odds[cell], model.hit_log_odds, model)
        observed[cell] = True
        swept[cell] = False
    shape = occupancy.grid.shape
    return {"log_odds": log_odds.reshape(shape), "observed": observed.reshape(shape), "swept": swept.reshape(shape)}


@pytest.mark.parametrize("seed", range(6))
def test_contacts_are_a_hit_then_unswept_as_done_by_hand(seed):
    rng = np.random.default_rng(seed)
    occupancy = OccupancyGrid(VoxelGrid((6, 5, 4), 0.1), prior=float(rng.uniform(0.2, 0.8)))
    start = rng.choice([-np.inf, -2.5, -2.0, -1.0, 0.0, 1.0, 3.5, 3.6, np.inf], size=occupancy.grid.shape)
    occupancy.set_log_odds(start.astype(np.float32), observed=rng.random(occupancy.grid.shape) < 0.3)
    occupancy.set_swept(rng.random(occupancy.grid.shape) < 0.5)
    held = occupancy.copy()
    held_arrays = (held.log_odds.copy(), held.observed.copy(), held.swept.copy())
    if seed % 2:
        cells = rng.random(occupancy.grid.shape) < 0.2
    else:
        cells = rng.choice(occupancy.grid.num_cells, size=int(rng.integers(1, 60)))  # with repeats: each cell once
    expected = contact_reference(occupancy, cells)
    state_before = occupancy.state_id
    count = occupancy.integrate_contacts(cells)
    assert count == (int(cells.sum()) if cells.dtype == bool else len(np.unique(cells)))
    assert occupancy.state_id != state_before
    for name, array in expected.items():
        np.testing.assert_array_equal(getattr(occupancy, name), array, err_msg=name)
    # A copy taken before never sees the contacts (copy-on-write).
    for array, before in zip((held.log_odds, held.observed, held.swept), held_arrays):
        np.testing.assert_array_equal(array, before)


def test_contacts_on_unswept_cells_and_no_contacts():
    occupancy = scanned_grid()
    occupancy.mark_swept(np.ones(occupancy.grid.shape, dtype=bool))
    occupancy.integrate_contacts([0, 1])
    assert not occupancy.swept.reshape(-1)[[0, 1]].any() and occupancy.swept.reshape(-1)[2:].all()
    swept = occupancy.swept
    assert occupancy.integrate_contacts([0]) == 1  # already unswept: a hit only
    np.testing.assert_array_equal(occupancy.swept, swept)
    state = occupancy.state_id
    assert occupancy.integrate_contacts(np.zeros(0, dtype=np.int64)) == 0
    assert occupancy.integrate_contacts(np.zeros(occupancy.grid.shape, dtype=bool)) == 0
    assert occupancy.state_id == state  # nothing touched: the state is the same


@pytest.mark.parametrize(
    "cells, error, match",
    [
        ([3, 90], CellOutOfGridError, "90"),
        ([-1], CellOutOfGridError, "-1"),
        ([1.5], InvalidParameterError, "float64"),
        (np.zeros((2, 2), dtype=bool), InvalidParameterError, "shape"),
    ],
)
def test_bad_contact_cells_change_nothing(cells, error, match):
    occupancy = scanned_grid()
    occupancy.mark_swept(np.ones(occupancy.grid.shape, dtype=bool))
    before = (occupancy.log_odds.copy(), occupancy.observed.copy(), occupancy.swept.copy())
    state = occupancy.state_id
    with pytest.raises(error, match=match) as info:
        occupancy.integrate_contacts(cells)
    assert isinstance(info.value, ValueError)
    assert occupancy.state_id == state
    for array, expected in zip((occupancy.log_odds, occupancy.observed, occupancy.swept), before):
        np.testing.assert_array_equal(array, expected)


# -- RigidTransform (or anything with GetAsMatrix4) wherever a pose is taken -----------------------------------


class Pose:
    """A pose that is not an array: only ``GetAsMatrix4()``, as pydrake's RigidTransform has."""

    def __init__(self, matrix):
        self._matrix = np.asarray(matrix, dtype=np.float64)

    def GetAsMatrix4(self):
        return self._matrix.copy()


def camera_case():
    intrinsics = PinholeIntrinsics(6, 4, 3.0, 3.0, 2.5, 1.5)
    X_WC = np.eye(4)
    X_WC[:3, :3] = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]  # looking along +x
    X_WC[:3, 3] = [0.05, 0.15, 0.15]
    depth = np.full((4, 6), 0.62, dtype=np.float32)
    depth[0, 0] = np.inf
    return depth, intrinsics, X_WC


@pytest.mark.parametrize("pose_type", ["duck", "RigidTransform"])
def test_poses_may_be_rigid_transforms(pose_type):
    depth, intrinsics, X_WC = camera_case()
    if pose_type == "duck":
        pose = Pose(X_WC)
    else:
        RigidTransform = pytest.importorskip("pydrake.math").RigidTransform
        pose = RigidTransform(X_WC)
    np.testing.assert_array_equal(validate_rigid_transform(pose, "X"), X_WC)
    np.testing.assert_allclose(back_project(depth, intrinsics, pose), back_project(depth, intrinsics, X_WC))
    with_matrix = OccupancyGrid(VoxelGrid((10, 3, 3), 0.1))
    with_pose = OccupancyGrid(VoxelGrid((10, 3, 3), 0.1))
    assert with_matrix.integrate_depth_image(depth, intrinsics, X_WC, max_range=1.0) == with_pose.integrate_depth_image(
        depth, intrinsics, pose, max_range=1.0
    )
    np.testing.assert_array_equal(with_pose.log_odds, with_matrix.log_odds)
    assert with_pose.observed.any()


def test_a_pose_that_is_not_rigid_is_named():
    scaled = np.diag([2.0, 1.0, 1.0, 1.0])
    with pytest.raises(InvalidSensorDataError, match="X_WC must be a rigid transform"):
        back_project(np.ones((4, 6), dtype=np.float32), PinholeIntrinsics(6, 4, 3.0, 3.0, 2.5, 1.5), Pose(scaled))


def test_back_projection_is_the_pinhole_model():
    depth, intrinsics, X_WC = camera_case()
    depth[1, 2] = 0.0
    depth[2, 3] = np.nan
    points = back_project(depth, intrinsics, X_WC)
    rows, columns = np.mgrid[0:4, 0:6]
    d = depth.astype(np.float64)
    finite = np.isfinite(d.reshape(-1)) & (d.reshape(-1) > 0)
    d = np.where(np.isfinite(d), d, 0.0)
    points_C = np.stack([(columns - 2.5) / 3.0 * d, (rows - 1.5) / 3.0 * d, d], axis=-1).reshape(-1, 3)
    expected = points_C @ X_WC[:3, :3].T + X_WC[:3, 3]
    np.testing.assert_allclose(points[finite], expected[finite], rtol=0, atol=1e-12)
    assert np.all(np.isnan(points[~finite]))


# -- layout: no import cycle in the core, no pydrake --------------------------------------------------------


def module_imports(path: Path) -> set[str]:
    """drake_belief modules that a module imports when it is imported (not inside functions or TYPE_CHECKING)."""
    tree = ast.parse(path.read_text())
    found: set[str] = set()

    def visit(nodes):
        for node in nodes:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            if isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module:
                found.add(node.module)
                if node.module == "drake_belief":
                    found.update(f"drake_belief.{alias.name}" for alias in node.names)
            if isinstance(node, (ast.If, ast.Try, ast.ClassDef, ast.With)):
                visit(ast.iter_child_nodes(node))

    visit(tree.body)
    return found


def core_modules() -> dict[str, Path]:
    """Every module of the core, its subpackages' (``drake_belief.evaluation``) included, but not the package."""
    modules = {}
    for path in sorted(CORE.rglob("*.py")):
        parts = path.relative_to(CORE).with_suffix("").parts
        parts = parts[:-1] if parts[-1] == "__init__" else parts
        if parts:
            modules[".".join(("drake_belief", *parts))] = path
    return modules


def test_the_core_has_no_import_cycle_and_never_imports_pydrake():
    modules = core_modules()
    graph = {}
    for name, path in modules.items():
        imports = module_imports(path)
        assert not any(i == "pydrake" or i.startswith("pydrake.") for i in imports), name
        graph[name] = sorted(i for i in imports if i in modules)
    state: dict[str, int] = {}

    def visit(name, chain):
        if state.get(name) == 1:
            raise AssertionError("import cycle: " + " -> ".join([*chain, name]))
        if state.get(name) == 2:
            return
        state[name] = 1
        for other in graph[name]:
            visit(other, [*chain, name])
        state[name] = 2

    for name in graph:
        visit(name, [])
    assert "drake_belief.integration" not in graph["drake_belief.grid"]
    # the grid's layers: index maths, then the sensor model and the workspace, then the occupancy grid
    assert not {"drake_belief.grid", "drake_belief.sensor_model", "drake_belief._workspace"} & set(
        graph["drake_belief.voxel_grid"]
    )
    assert "drake_belief.grid" not in graph["drake_belief.sensor_model"]
    assert "drake_belief.grid" not in graph["drake_belief._workspace"]
    # kernels never touch the grid
    assert graph["drake_belief._raycast"] == ["drake_belief._jit", "drake_belief._threads", "drake_belief.camera"]
    assert graph["drake_belief._threads"] == []  # the worker threads know no kernel either
    assert "drake_belief.grid" not in graph["drake_belief._ray_selection"]


@pytest.mark.parametrize("name", sorted(core_modules()))
def test_each_core_module_imports_alone(name):
    result = subprocess.run([sys.executable, "-c", f"import {name}"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr


def test_public_names_stay_importable():
    import drake_belief
    from drake_belief import integration

    for name in ("PinholeIntrinsics", "IntegrationStats", "OccupancyGrid", "back_project", "GridTooLargeError"):
        assert hasattr(drake_belief, name) and name in drake_belief.__all__
    assert integration.PinholeIntrinsics is drake_belief.PinholeIntrinsics
    assert integration.IntegrationStats is drake_belief.IntegrationStats
    assert importlib.import_module("drake_belief.camera").PinholeIntrinsics is drake_belief.PinholeIntrinsics


def test_integration_stats_lives_in_scan_rays_and_grid_stays_within_the_module_size_rule():
    """The module-size rule (about 600 lines at most): the scan preparation and ``IntegrationStats`` left grid.py."""
    import drake_belief
    from drake_belief import grid, scan_rays

    assert drake_belief.IntegrationStats is scan_rays.IntegrationStats
    assert drake_belief.IntegrationStats.__module__ == "drake_belief.scan_rays"
    assert "IntegrationStats" not in grid.__all__  # one home, no re-export
    lines = Path(grid.__file__).read_text(encoding="utf-8").count("\n")
    assert lines < 600, f"drake_belief/grid.py has {lines} lines"


def test_scan_rays_count_what_the_grid_reports():
    """The prepared rays carry the point counts that integrate_points / integrate_depth_image report."""
    from drake_belief import scan_rays

    voxels = VoxelGrid((16, 16, 16), 0.1)
    points = np.array([[0.55, 0.55, 0.55], [1.2, 0.3, 0.4], [np.nan, 0.1, 0.1], [5.0, 0.2, 0.2]])
    origin = np.array([0.05, 0.05, 0.05])
    rays = scan_rays.point_cloud_rays(voxels, points, origin, 1.0, False, None)
    assert rays.ends.shape == (3, 3) and rays.cut.tolist() == [False, True, True] and rays.collapse
    occupancy = OccupancyGrid(voxels)
    stats = occupancy.integrate_points(points, origin, 1.0)
    assert rays.stats(stats.cells_hit, stats.cells_freed) == stats
    assert stats.points_skipped_nonfinite == 1 and stats.points_cut_at_max_range == 2

    camera = PinholeIntrinsics(width=4, height=3, fx=3.0, fy=3.0, cx=2.0, cy=1.5)
    depth = np.array([[0.5, 0.0, np.inf, np.nan], [0.5, 0.5, 0.5, 0.5], [0.5, 0.5, 0.5, 3.0]])
    X_WC = np.eye(4)
    X_WC[:3, 3] = [0.8, 0.8, 0.05]
    rays = scan_rays.depth_image_rays(voxels, depth, camera, X_WC, 1.0, True, 1)
    stats = occupancy.integrate_depth_image(depth, camera, X_WC, 1.0, threads=1)
    assert rays.threads == 1 and rays.cut.sum() >= 1
    assert rays.stats(stats.cells_hit, stats.cells_freed) == stats
    assert (stats.points_too_close, stats.no_return_rays_carved, stats.points_skipped_nonfinite) == (1, 1, 1)
    with pytest.raises(InvalidSensorDataError, match="sensor_origin_W"):
        scan_rays.sensor_origin_units(voxels, np.array([1e12, 0.0, 0.0]), "sensor_origin_W")


def test_many_scans_into_one_grid_equal_the_reference_scan_by_scan():
    """The scan's work marks are cleared after each scan: a sequence of scans stays exact."""
    from integration_reference import reference_integrate_points

    rng = np.random.default_rng(11)
    occupancy = OccupancyGrid(VoxelGrid((13, 9, 7), 0.1, (-0.3, 0.2, 0.0)), prior=0.45)
    lower, upper = occupancy.grid.origin, occupancy.grid.upper
    for scan in range(25):
        sensor = rng.uniform(lower - 0.5, upper + 0.5)
        points = rng.uniform(lower - 0.2, upper + 0.2, size=(int(rng.integers(1, 80)), 3))
        max_range = None if scan % 3 else 0.6
        expected = reference_integrate_points(occupancy, points, sensor, max_range)
        occupancy.integrate_points(points, sensor, max_range=max_range, every_ray=True)
        np.testing.assert_array_equal(occupancy.log_odds, expected["log_odds"], err_msg=f"scan {scan}")
        np.testing.assert_array_equal(occupancy.observed, expected["observed"], err_msg=f"scan {scan}")


@pytest.mark.parametrize("rays", [1, 3, 400])
def test_sparse_and_dense_scans_of_a_large_grid_equal_the_reference(rays):
    """A few short rays in a large grid take the sparse path (flagged chunks), many long rays the dense one."""
    from integration_reference import reference_integrate_points

    rng = np.random.default_rng(rays)
    occupancy = OccupancyGrid(VoxelGrid((64, 48, 40), 0.05), prior=0.35)
    for _ in range(4):
        sensor = rng.uniform([0.2, 0.2, 0.2], [3.0, 2.2, 1.8])
        points = sensor + rng.normal(scale=0.08 if rays < 10 else 0.6, size=(rays, 3))
        expected = reference_integrate_points(occupancy, points, sensor)
        occupancy.integrate_points(points, sensor, every_ray=True)
        np.testing.assert_array_equal(occupancy.log_odds, expected["log_odds"])
        np.testing.assert_array_equal(occupancy.observed, expected["observed"])


# -- extreme but finite scans: integrated in time and memory bounded by the cells they touch -----------------------


def _extreme_scans():
    rng = np.random.default_rng(21)
    azimuth = np.linspace(0.0, 2.0 * np.pi, 3000, endpoint=False)
    across = np.linspace(-0.3, 0.3, 3000)
    far = rng.uniform(-2.0, 2.0, (3000, 3))
    far[0] = (1e6, 0.0, 0.0)
    huge = rng.uniform(-2.0, 2.0, (3000, 3))
    huge[:1500] = 1e300 * rng.normal(size=(1500, 3))
    return {
        # One elevation (a planar lidar): the elevation axis has no spread, so the old binning sized its azimuth
        # bins by an area of 1e-300 and allocated without bound (MemoryError).
        # (Ends off cell boundaries, where every_ray=True casts in OctoMap's arithmetic and may differ by a cell.)
        "planar ring": np.stack([2.0 * np.cos(azimuth), 2.0 * np.sin(azimuth), np.full_like(azimuth, 0.013)], axis=1),
        # A flat fan (all rays in one plane through the sensor): the same in the image-plane binning.
        "flat fan": np.stack([np.full_like(across, 2.03), across, np.full_like(across, 0.013)], axis=1),
        "fan 1e-9 m thick": np.stack(
            [np.full(3000, 2.03), 0.013 + rng.uniform(-1e-9, 1e-9, 3000), rng.uniform(-1.0, 1.0, 3000)], axis=1
        ),
        "a point 1e6 m away": far,
        "coordinates near 1e300": huge,
    }


@pytest.mark.parametrize("name", sorted(_extreme_scans()))
def test_extreme_finite_scans_integrate_like_every_ray(name):
    points = _extreme_scans()[name]
    grid = VoxelGrid((50, 50, 20), 0.1, origin=(-2.5, -2.5, -1.0))
    default, every = OccupancyGrid(grid, prior=0.5), OccupancyGrid(grid, prior=0.5)
    sensor = np.array([0.0, 0.0, 0.013])  # in the plane of the flat scans
    stats = default.integrate_points(points, sensor, max_range=None)
    reference = every.integrate_points(points, sensor, max_range=None, every_ray=True)
    assert stats.points_integrated == reference.points_integrated > 0
    assert stats.cells_hit == reference.cells_hit
    if name in ("planar ring", "flat fan"):  # every ray of a one-sided scan is on its edge: all are cast
        np.testing.assert_array_equal(default.log_odds, every.log_odds)
        np.testing.assert_array_equal(default.observed, every.observed)
    else:  # collapsing may drop a ray; never a hit, and never a cell that no ray crosses
        assert not np.any(default.observed & ~every.observed)


def test_tiny_cells_and_a_far_sensor_are_integrated_or_refused_by_name():
    rng = np.random.default_rng(22)
    grid = VoxelGrid((40, 40, 40), 1e-9, origin=(0.0, 0.0, 0.0))
    occupancy = OccupancyGrid(grid, prior=0.5)
    points = rng.uniform(0.0, 4e-8, (2000, 3))
    stats = occupancy.integrate_points(points, (0.5, 0.5, 0.5))  # 5e8 cells away: representable
    assert stats.points_integrated == 2000 and stats.cells_hit > 0
    before = occupancy.state_id
    with pytest.raises(InvalidSensorDataError, match="too far from the grid"):
        occupancy.integrate_points(points, (10.0, 0.0, 0.0))  # 1e10 cells away
    assert occupancy.state_id == before


# -- numbers of the wrong kind are refused, not read as something else ------------------------------------------


@pytest.mark.parametrize(
    "args, match",
    [
        (((True, 2, 2), 0.1), "shape must be three integers"),
        ((("3", 2, 2), 0.1), "shape must be three integers"),
        (((2, float("nan"), 2), 0.1), "shape must be three integers"),
        (((2, 2, 2), True), "resolution must be a number"),
        (((2, 2, 2), "0.1"), "resolution must be a number"),
        (((2, 2, 2), 0.1, ("0", "0", "0")), "origin must be three finite numbers"),
        (((2, 2, 2), 0.1, (True, False, False)), "origin must be three finite numbers"),
    ],
)
def test_grid_counts_and_lengths_of_the_wrong_kind(args, match):
    with pytest.raises(InvalidGridError, match=match):
        VoxelGrid(*args)


def test_integral_float_counts_still_make_a_grid():
    assert VoxelGrid((2.0, np.int64(3), np.float32(4.0)), np.float32(0.5)).shape == (2, 3, 4)


@pytest.mark.parametrize("kwargs", [{"prior": "0.5"}, {"prior": True}, {"swept_occupancy": np.array([0.01])}])
def test_grid_probabilities_of_the_wrong_kind(kwargs):
    with pytest.raises(InvalidProbabilityError, match="must be a number in"):
        OccupancyGrid(VoxelGrid((2, 2, 2), 0.1), **kwargs)


def test_state_arrays_of_the_wrong_kind_change_nothing():
    occupancy = scanned_grid()
    before, state = occupancy.log_odds.copy(), occupancy.state_id
    shape = occupancy.grid.shape
    for call, match in (
        (lambda: occupancy.set_probabilities(np.ones(shape, dtype=bool)), "dtype bool"),
        (lambda: occupancy.set_probabilities(np.full(shape, "0.5")), "dtype <U3"),
        (lambda: occupancy.set_log_odds(np.zeros(shape, dtype=bool)), "dtype bool"),
        (lambda: occupancy.set_log_odds(np.full(shape, "1.0")), "dtype <U3"),
        (lambda: occupancy.set_log_odds(np.full(shape, None)), "dtype object"),
    ):
        with pytest.raises(InvalidProbabilityError, match=match):
            call()
    assert occupancy.state_id == state
    np.testing.assert_array_equal(occupancy.log_odds, before)


@pytest.mark.parametrize("origin", [(True, False, False), ("0", "0", "0"), np.zeros(3, dtype=bool)])
def test_a_sensor_origin_of_the_wrong_kind(origin):
    occupancy = scanned_grid()
    state = occupancy.state_id
    with pytest.raises(InvalidSensorDataError, match="sensor_origin_W must be three finite numbers"):
        occupancy.integrate_points(np.array([[0.3, 0.1, 0.1]]), origin)
    assert occupancy.state_id == state


@pytest.mark.parametrize("every_ray", [1, 0, "yes", None])
def test_every_ray_must_be_a_bool(every_ray):
    occupancy = scanned_grid()
    state = occupancy.state_id
    with pytest.raises(InvalidSensorDataError, match="every_ray must be a bool"):
        occupancy.integrate_points(np.array([[0.3, 0.1, 0.1]]), np.zeros(3), every_ray=every_ray)
    assert occupancy.state_id == state


@pytest.mark.parametrize("width", [float("inf"), float("nan"), True, 640.5])
def test_intrinsics_sizes_of_the_wrong_kind(width):
    class Camera:
        height, fx, fy, cx, cy = 480, 500.0, 500.0, 320.0, 240.0

    camera = Camera()
    camera.width = width  # pyright: ignore[reportAttributeAccessIssue]
    with pytest.raises(InvalidSensorDataError, match="width must be a positive integer"):
        PinholeIntrinsics.from_any(camera)
