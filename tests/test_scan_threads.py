"""Scans cast in several threads, wide (lidar) scans, and a scan's work arrays.

The casting may split a scan's rays into parts cast at once; the result must
not depend on the thread count, and the exact path (``every_ray``) must still
equal the slow reference cell for cell: random scans with a sensor inside and
outside the grid, rays leaving the grid, rays passing it by, rays along cell
boundaries. A rotating-lidar scan (the benchmark's outdoor scene) agrees with
OctoMap itself whatever the thread count.
"""

import numpy as np
import pyoctomap
import pytest
from integration_reference import reference_integrate_points

from drake_belief import (
    InvalidParameterError,
    OccupancyGrid,
    PinholeIntrinsics,
    VoxelGrid,
    _ray_selection,
    _raycast,
    _threads,
    _workspace,
)
from drake_belief.testing import octomap_agreement, outdoor_grid, outdoor_scene


@pytest.fixture
def always_split(monkeypatch):
    """Split every scan, however small, into the parts its thread count asks for (the ray selection too)."""
    monkeypatch.setattr(_raycast, "MIN_VISITS_PER_THREAD", 0)
    monkeypatch.setattr(_ray_selection, "MIN_RAYS_FOR_TWO_THREADS", 0)


def random_scan(rng):
    """A random grid, sensor and cloud: long rays leaving the grid, rays missing it, rays along cell boundaries."""
    shape = tuple(int(v) for v in rng.integers(5, 16, size=3))
    resolution = float(rng.choice([0.05, 0.1, 0.2]))
    occupancy = OccupancyGrid(
        VoxelGrid(shape, resolution, rng.integers(-5, 5, size=3) * resolution), prior=float(rng.uniform(0.2, 0.8))
    )
    lower, upper = occupancy.grid.origin, occupancy.grid.upper
    span = upper - lower
    kind = rng.integers(4)
    if kind == 0:
        sensor = rng.uniform(lower, upper)
    elif kind == 1:  # outside the grid
        sensor = lower - rng.uniform(0.1, 1.5, size=3) * span
    else:  # on cell boundaries (inside or on the grid's faces)
        sensor = lower + rng.integers(0, np.array(shape) + 1) * resolution
    count = int(rng.integers(20, 400))
    points = rng.uniform(lower - 0.5 * span, upper + 0.5 * span, size=(count, 3))
    if kind == 3:  # rays along cell boundary planes: one coordinate of the points on the sensor's boundary
        axis = rng.integers(3, size=count)
        points[np.arange(count), axis] = sensor[axis]
    if rng.random() < 0.3:  # rays far beyond the grid
        offsets = points - sensor
        points = sensor + offsets * 10.0 ** rng.uniform(2, 6, size=(count, 1))
    if rng.random() < 0.3:  # a dense cluster: collapsing has something to do
        points = np.concatenate([points, rng.normal(rng.uniform(lower, upper), 0.3 * resolution, size=(300, 3))])
    max_range = None if rng.random() < 0.6 else float(rng.uniform(0.3, 1.0) * np.linalg.norm(span))
    return occupancy, points, sensor, max_range


def scan_with(occupancy, points, sensor, max_range, threads, every_ray):
    other = occupancy.copy()
    stats = other.integrate_points(points, sensor, max_range=max_range, every_ray=every_ray, threads=threads)
    return other, stats


def test_every_thread_count_gives_the_reference_scan(always_split):
    rng = np.random.default_rng(13)
    for trial in range(40):
        occupancy, points, sensor, max_range = random_scan(rng)
        expected = reference_integrate_points(occupancy, points, sensor, max_range)
        for threads in (1, 2, 3):
            exact, stats = scan_with(occupancy, points, sensor, max_range, threads, every_ray=True)
            message = f"trial {trial}, {threads} threads"
            np.testing.assert_array_equal(exact.observed, expected["observed"], err_msg=message)
            np.testing.assert_array_equal(exact.log_odds, expected["log_odds"], err_msg=message)
            assert stats.cells_hit == len(expected["occupied"]) and stats.cells_freed == len(expected["free"])


def test_collapsed_scans_do_not_depend_on_the_thread_count(always_split):
    rng = np.random.default_rng(17)
    for trial in range(40):
        occupancy, points, sensor, max_range = random_scan(rng)
        one, one_stats = scan_with(occupancy, points, sensor, max_range, 1, every_ray=False)
        for threads in (2, 3, 5):
            many, stats = scan_with(occupancy, points, sensor, max_range, threads, every_ray=False)
            np.testing.assert_array_equal(many.log_odds, one.log_odds, err_msg=f"trial {trial}, {threads} threads")
            np.testing.assert_array_equal(many.observed, one.observed, err_msg=f"trial {trial}, {threads} threads")
            assert stats == one_stats


def test_split_scan_leaves_the_work_arrays_clean(always_split):
    occupancy = OccupancyGrid(VoxelGrid((30, 30, 30), 0.1))
    rng = np.random.default_rng(3)
    occupancy.integrate_points(rng.uniform(0.0, 3.0, size=(2000, 3)), (1.5, 1.5, 1.5), threads=4)
    assert not occupancy._marks.any() and not occupancy._dirty.any()


def test_shared_parts_go_to_their_own_thread_first_then_to_whoever_is_free():
    parts = _threads.SharedParts(10, 3)  # runs [0, 3), [3, 6), [6, 10)
    assert [parts.take(0) for _ in range(3)] == [0, 1, 2]
    assert parts.take(0) == 9  # its run done: the last part of the longest run left (thread 2's)
    assert parts.take(2) == 6
    assert parts.take(1) == 3
    assert parts.take(0) == 5  # runs left: [4, 6) and [7, 9), as long: the first one's last part
    assert [parts.take(2), parts.take(2), parts.take(2)] == [7, 8, 4]
    assert parts.take(0) == parts.take(1) == parts.take(2) == -1
    few = _threads.SharedParts(2, 3)  # more threads than parts: thread 0's run is empty
    assert sorted([few.take(0), few.take(0), few.take(0)]) == [-1, 0, 1]
    assert few.take(1) == few.take(2) == -1


def test_shared_parts_are_each_taken_once_by_racing_threads():
    import threading

    parts = _threads.SharedParts(5000, 4)
    taken = [[] for _ in range(4)]

    def drain(thread):
        while (p := parts.take(thread)) >= 0:
            taken[thread].append(p)

    workers = [threading.Thread(target=drain, args=(t,)) for t in range(4)]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join()
    assert sorted(sum(taken, [])) == list(range(5000))


def test_a_failing_part_stops_the_sharing_and_its_error_is_raised():
    import threading
    import time

    done = []
    started = threading.Event()

    def work(p):
        if p == 0:  # the calling thread's first part fails once the worker has begun
            started.wait(5.0)
            raise MemoryError(f"part {p}")
        started.set()
        time.sleep(0.001)
        done.append(p)

    with pytest.raises(MemoryError, match="part 0"):
        _threads.run_shared(1000, 2, work)
    assert 0 < len(done) < 999  # the worker stopped taking parts

    def worker_fails(p):
        if threading.current_thread() is not threading.main_thread():
            raise ValueError(f"worker part {p}")
        time.sleep(0.01)  # (so that the worker gets a part before the calling thread has taken them all)

    with pytest.raises(ValueError, match="worker part"):
        _threads.run_shared(16, 2, worker_fails)


def test_a_slowed_thread_casts_less_of_the_scan_and_the_scan_is_the_same(always_split, monkeypatch):
    """A worker slowed (by another process on its core) leaves its parts to the calling thread; each part is
    cast once, and the grid is the one-thread scan's."""
    import threading
    import time

    rng = np.random.default_rng(23)
    occupancy = OccupancyGrid(VoxelGrid((30, 30, 30), 0.1))
    points = rng.uniform(-1.0, 4.0, size=(3000, 3))
    one = occupancy.copy()
    one.integrate_points(points, (1.5, 1.5, 1.5), threads=1)
    cast_part = _raycast.cast_part
    cast = []

    def slowed(*arguments):
        if threading.current_thread() is not threading.main_thread():
            time.sleep(0.05)
        cast.append((threading.current_thread() is threading.main_thread(), int(arguments[7]), int(arguments[8])))
        cast_part(*arguments)

    monkeypatch.setattr(_raycast, "cast_part", slowed)
    two = occupancy.copy()
    two.integrate_points(points, (1.5, 1.5, 1.5), threads=2)
    np.testing.assert_array_equal(two.log_odds, one.log_odds)
    np.testing.assert_array_equal(two.observed, one.observed)
    spans = sorted((first, last) for _, first, last in cast)
    assert len(spans) == 2 * _raycast.PARTS_PER_THREAD
    assert spans[0][0] == 0 and all(a[1] == b[0] for a, b in zip(spans, spans[1:]))  # consecutive, none twice
    assert sum(main for main, _, _ in cast) > _raycast.PARTS_PER_THREAD  # the calling thread took the worker's


def test_random_scan_in_two_threads_agrees_with_octomap(always_split):
    rng = np.random.default_rng(5)
    resolution = 0.1
    grid = VoxelGrid((40, 40, 20), resolution, (-2.0, -2.0, -1.0))
    sensor = np.float32([0.013, -0.027, 0.0519]).astype(np.float64)
    points = np.concatenate(
        [
            rng.uniform(-2.0, 2.0, size=(3000, 3)),
            rng.normal((1.0, 0.5, 0.3), 0.2, size=(3000, 3)),
            rng.uniform(-50.0, 50.0, size=(200, 3)),
        ]
    )  # rays leaving the grid
    points = points.astype(np.float32).astype(np.float64)
    tree = pyoctomap.OcTree(resolution)
    tree.insertPointCloud(points, sensor)
    for every_ray, at_least in ((True, 1.0), (False, 0.999)):
        ours = OccupancyGrid(grid, prior=0.5)
        ours.integrate_points(points, sensor, every_ray=every_ray, threads=2)
        _, touched, mismatches = octomap_agreement(ours, tree)
        assert touched >= at_least, (every_ray, mismatches)


@pytest.fixture(scope="module")
def lidar_scan():
    return outdoor_scene(rings=32, azimuths=800)


def test_lidar_scan_agrees_with_octomap_in_any_thread_count(lidar_scan):
    """A 360-degree scan: its edge rays are found in azimuth and elevation, and collapsing stays accurate."""
    points, sensor = lidar_scan
    resolution = 0.4
    grid = outdoor_grid(resolution)
    tree = pyoctomap.OcTree(resolution)
    tree.insertPointCloud(points, sensor)
    scans = {}
    for threads in (1, 2):
        ours = OccupancyGrid(grid, prior=0.5)
        ours.integrate_points(points, sensor, threads=threads)
        scans[threads] = ours
        _, touched, mismatches = octomap_agreement(ours, tree)
        print(f"lidar, {len(points)} points, {threads} threads: {touched:.5%} of touched cells agree ({mismatches})")
        assert touched >= 0.999
    np.testing.assert_array_equal(scans[1].log_odds, scans[2].log_odds)
    np.testing.assert_array_equal(scans[1].observed, scans[2].observed)


def test_wide_scan_edges_are_its_rim_not_its_interior(lidar_scan):
    points, sensor = lidar_scan
    edge = _ray_selection.boundary_rays(sensor, points, _ray_selection.EDGE_BIN_FACTOR)
    elevation = np.degrees(np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1])))
    lowest = elevation < elevation.min() + 0.5
    assert edge[lowest].all()  # the lowest ring is the scan's rim
    assert edge.mean() < 0.25  # most rays see rays all around them (a plane projection made half of them edge)


@pytest.mark.parametrize("threads", [0, -1, 65, 1.5, "2", True])
def test_bad_thread_count(threads):
    occupancy = OccupancyGrid(VoxelGrid((10, 10, 10), 0.1))
    state = occupancy.state_id
    with pytest.raises(InvalidParameterError, match="threads"):
        occupancy.integrate_points(np.array([[0.55, 0.55, 0.55]]), (0.05, 0.05, 0.05), threads=threads)
    with pytest.raises(InvalidParameterError, match="threads"):
        occupancy.integrate_depth_image(
            np.ones((2, 2), np.float32), PinholeIntrinsics(2, 2, 1.0, 1.0, 0.5, 0.5), np.eye(4), threads=threads
        )
    assert occupancy.state_id == state and not occupancy.observed.any()


@pytest.mark.parametrize("flag_chunks", [False, True])
def test_collecting_the_marks_word_by_word_equals_numpy(flag_chunks):
    """The collection reads eight marks at a time: the same hit and free cells, in order, for any slab bounds."""
    rng = np.random.default_rng(5)
    shape = np.array([7, 11, 13], dtype=np.int64)  # 1001 cells: the slabs end off word boundaries
    num_cells = int(np.prod(shape))
    for trial in range(40):
        marks = np.zeros(num_cells, dtype=np.uint8)
        begin, end = sorted(int(v) for v in rng.integers(0, num_cells + 1, size=2))
        density = rng.choice([0.0, 0.01, 0.3, 1.0])
        inside = np.arange(begin, end)
        marked = inside[rng.random(inside.size) < density]
        marks[marked] = rng.choice(np.array([1, 2], dtype=np.uint8), size=marked.size, p=[0.8, 0.2])
        if trial % 4 == 0 and end > begin:  # marks on the slab's first and last cells
            marks[[begin, end - 1]] = 1
        expected_hits, expected_frees = np.flatnonzero(marks == 2), np.flatnonzero(marks == 1)
        dirty = _raycast.dirty_flags(num_cells)
        if flag_chunks:
            dirty[np.unique(np.flatnonzero(marks) >> _raycast.CHUNK_BITS)] = 1
        ends = np.zeros((expected_hits.size, 3))  # a hit list's room is one cell per ray; these rays are cut
        cut = np.ones(expected_hits.size, dtype=np.bool_)
        hits, frees = _raycast.finish_scan(ends, cut, shape, marks, dirty, begin, end, flag_chunks)
        np.testing.assert_array_equal(hits, expected_hits, err_msg=f"trial {trial}")
        np.testing.assert_array_equal(frees, expected_frees, err_msg=f"trial {trial}")
        assert not marks.any() and not dirty.any()


def test_default_thread_count_is_sensible():
    assert 1 <= _workspace.DEFAULT_SCAN_THREADS <= 2


def test_a_gone_grids_work_arrays_serve_the_next_grid_of_its_size():
    grid = VoxelGrid((17, 19, 23), 0.1)  # a size no other test uses
    first = OccupancyGrid(grid)
    first.integrate_points(np.array([[1.0, 1.0, 1.0]]), (0.05, 0.05, 0.05))
    marks = first._marks
    del first
    second = OccupancyGrid(grid)
    before = second.state_id
    stats = second.integrate_points(np.array([[1.0, 1.0, 1.0]]), (0.05, 0.05, 0.05))
    assert second._marks is marks and not marks.any()
    assert stats.cells_hit == 1 and second.state_id != before
    third = OccupancyGrid(grid)  # while the second lives, a grid of its size gets arrays of its own
    third.integrate_points(np.array([[1.0, 1.0, 1.0]]), (0.05, 0.05, 0.05))
    assert third._marks is not marks
    np.testing.assert_array_equal(third.log_odds, second.log_odds)


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="no fork here")
# Forking a process with worker threads is the case under test (Python 3.12 warns about it); a child
# that deadlocks is killed at the deadline below and fails the test, so the suite cannot hang.
@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded:DeprecationWarning")
def test_split_scan_works_in_a_forked_child(always_split):
    """The worker threads do not survive a fork: a child makes its own (instead of waiting for none)."""
    import os
    import signal
    import time

    occupancy = OccupancyGrid(VoxelGrid((20, 20, 20), 0.1))
    points = np.random.default_rng(2).uniform(0.0, 2.0, size=(500, 3))
    occupancy.copy().integrate_points(points, (1.0, 1.0, 1.0), threads=2)  # the parent's pool exists
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: scan in two threads, report, and leave at once
        try:
            stats = occupancy.integrate_points(points, (1.0, 1.0, 1.0), threads=2)
            os.write(write, str(stats.cells_hit).encode())
        finally:
            os._exit(0)
    os.close(write)
    deadline = time.monotonic() + 120.0
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            pytest.fail("the forked child's split scan did not finish (waiting for worker threads it has not)")
        time.sleep(0.05)
    reported = os.read(read, 64).decode()
    os.close(read)
    expected = occupancy.copy().integrate_points(points, (1.0, 1.0, 1.0), threads=1).cells_hit
    assert status == 0 and reported == str(expected)
