"""Reliability of the grid side (hangs, read-only installs, robots, arithmetic): each test failed before the fix.

Hangs run in a subprocess under a timeout, so that a regression fails instead of hanging the suite.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest

from drake_belief import (
    GridTooLargeError,
    InvalidGridError,
    InvalidSensorDataError,
    OccupancyGrid,
    PinholeIntrinsics,
    VoxelGrid,
)
from drake_belief._workspace import available_memory_bytes

REPOSITORY = Path(__file__).resolve().parents[1]


def _drop_file_permission_override() -> None:
    """In a child running as root: drop CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH from the bounding set.

    After exec, root then obeys file permissions, as a container's non-root user does.
    """
    libc = ctypes.CDLL(None, use_errno=True)
    for capability in (1, 2):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH
        if libc.prctl(24, capability, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP) failed")


def run_python(
    code: str, timeout: float, env: dict | None = None, cwd: str | None = None, obey_permissions: bool = False
) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter; a hang fails the test (TimeoutExpired) instead of the suite."""
    preexec = _drop_file_permission_override if obey_permissions and os.geteuid() == 0 else None
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=cwd,
        preexec_fn=preexec,
    )


# -- The uninterruptible hang, and precision loss far from the grid -------------------------------------


def test_sensor_origin_at_1e307_is_an_error_not_a_hang():
    result = run_python(
        """
        import numpy as np
        from drake_belief import OccupancyGrid, VoxelGrid, InvalidSensorDataError
        occupancy = OccupancyGrid(VoxelGrid((20, 20, 20), 0.05), prior=0.3)
        try:
            occupancy.integrate_points(np.array([[0.5, 0.5, 0.5]]), (1e307, 0.5, 0.5))
        except InvalidSensorDataError as error:
            print("ERROR", error)
        else:
            print("NO ERROR")
    """,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "ERROR sensor_origin_W" in result.stdout and "1e+307" in result.stdout


def test_traversal_is_bounded_whatever_the_origin():
    """The ray kernel itself returns on origins that validation would refuse (NaN, inf, 1e300 cells)."""
    result = run_python(
        """
        import numpy as np
        from drake_belief import _raycast
        shape = np.array([20, 20, 20], dtype=np.int64)
        marks = np.zeros(8000, dtype=np.uint8)
        dirty = _raycast.dirty_flags(8000)
        ends = np.array([[10.5, 10.5, 10.5], [1e300, 3.5, 2.5], [-1e308, 1e308, 0.5]])
        cut = np.zeros(3, dtype=np.bool_)
        for origin in ([np.inf, 10.5, 10.5], [np.nan, 1.0, 1.0], [1e300, 10.5, 10.5], [-np.inf, np.inf, 3.0],
                       [2.5, 2.5, 2.5]):
            hits, frees = _raycast.mark_scan(np.array(origin), ends, cut, np.arange(3), shape, marks, dirty)
            assert not marks.any() and not dirty.any() and len(frees) <= 3 * 60
        print("RETURNED")
    """,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "RETURNED" in result.stdout


@pytest.mark.parametrize("origin", [(1e17, 0.5, 0.5), (0.5, -3e8, 0.5), (0.5, 0.5, 1e306)])
def test_sensor_origin_too_far_for_a_cells_precision_is_an_error(origin):
    occupancy = OccupancyGrid(VoxelGrid((20, 20, 20), 0.05), prior=0.3)
    before = occupancy.log_odds.copy()
    with pytest.raises(InvalidSensorDataError, match=r"sensor_origin_W .*too far from the grid"):
        occupancy.integrate_points(np.array([[0.5, 0.5, 0.5]]), origin)
    np.testing.assert_array_equal(occupancy.log_odds, before)
    assert not occupancy.observed.any()


def test_sensor_origin_far_but_representable_still_frees_cells():
    occupancy = OccupancyGrid(VoxelGrid((20, 20, 20), 0.05), prior=0.3)
    stats = occupancy.integrate_points(np.array([[0.5, 0.52, 0.47]]), (1e5, 0.5, 0.5))
    assert stats.cells_hit == 1 and stats.cells_freed == 9  # cells 11..19 along x, between the point and the face


@pytest.mark.parametrize("translation", [1e307, 1e17])
def test_depth_camera_too_far_from_the_grid_is_an_error_not_skipped_pixels(translation):
    occupancy = OccupancyGrid(VoxelGrid((20, 20, 20), 0.05), prior=0.3)
    intrinsics = PinholeIntrinsics(4, 3, 2.0, 2.0, 1.5, 1.0)
    X_WC = np.eye(4)
    X_WC[:3, 3] = (translation, 0.5, 0.5)
    with pytest.raises(InvalidSensorDataError, match=r"X_WC .*too far from the grid"):
        occupancy.integrate_depth_image(np.full((3, 4), 1.0, dtype=np.float32), intrinsics, X_WC)
    assert not occupancy.observed.any()


# -- Importing from a read-only install with no writable home ----------------------------------------


def _read_only_install(root: Path) -> Path:
    """A copy of the core package under ``root``, made read-only; returns the folder to put on sys.path."""
    site = root / "site"
    shutil.copytree(
        REPOSITORY / "drake_belief",
        site / "drake_belief",
        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"),
    )
    for path in [site, *site.rglob("*")]:
        mode = path.stat().st_mode
        path.chmod(
            mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH) | stat.S_IROTH | (stat.S_IXOTH if path.is_dir() else 0)
        )
    return site


def _clean_environment(site: Path, home: Path, temporary: Path) -> dict:
    env = {
        key: value
        for key, value in os.environ.items()
        if key not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH", "HOME", "TMPDIR", "TEMP", "TMP")
    }
    env.update(PYTHONPATH=str(site), HOME=str(home), TMPDIR=str(temporary), PYTHONDONTWRITEBYTECODE="1")
    return env


@pytest.mark.parametrize("temporary_safe", [False, True])
def test_import_works_on_a_read_only_install_without_a_writable_home(temporary_safe):
    """numba's cache=True raised "no locator available" at import; now: a private temp cache, or none.

    With ``temporary_safe`` False, the temporary folder's cache folder exists but others may write to it
    (numba's cache index is a pickle): it is not used, and the kernels compile without a cache.
    """
    root = Path(tempfile.mkdtemp(prefix="drake_belief-readonly-"))
    try:
        root.chmod(0o755)
        site = _read_only_install(root)
        home = root / "home"
        home.mkdir()
        home.chmod(0o555)  # not writable, by anyone but root
        temporary = root / "tmp"
        temporary.mkdir()
        if not temporary_safe:
            unsafe = temporary / f"drake_belief-numba-cache-{os.getuid()}"
            unsafe.mkdir()
            unsafe.chmod(0o777)
        result = run_python(
            f"""
            import numpy as np
            import drake_belief
            from drake_belief import OccupancyGrid, VoxelGrid, _jit, _raycast
            assert drake_belief.__file__.startswith({str(site)!r}), drake_belief.__file__
            if {not temporary_safe}:  # the case that raised: a whole scan, compiled without a cache
                stats = OccupancyGrid(VoxelGrid((10, 10, 10), 0.1)).integrate_points(
                    np.array([[0.55, 0.55, 0.55]]), (0.05, 0.05, 0.05))
                assert stats.cells_hit == 1 and stats.cells_freed > 0, stats
            else:  # one small kernel, cached in the private temporary folder
                assert _raycast.length3(3.0, 4.0, 0.0) == 5.0
            print("CACHES", _jit.caches(_raycast.length3))
        """,
            timeout=600,
            env=_clean_environment(site, home, temporary),
            cwd=str(root),
            obey_permissions=True,
        )
        assert result.returncode == 0, result.stderr
        assert f"CACHES {temporary_safe}" in result.stdout, result.stdout
        cached = list((temporary / f"drake_belief-numba-cache-{os.getuid()}").rglob("*.nbi"))
        assert bool(cached) == temporary_safe
    finally:
        for path in [root, *root.rglob("*")]:
            if not path.is_symlink():
                path.chmod(0o755 if path.is_dir() else 0o644)
        shutil.rmtree(root, ignore_errors=True)


def test_jit_uses_numbas_cache_where_it_can():
    from drake_belief import _jit, _raycast

    assert _jit.caches(_raycast.mark_scan)  # the repository is writable here


# -- Robot instances without a query object --------------------------------------------------------


def test_filter_with_robot_instances_and_no_query_object_is_an_error_naming_the_port(panda):
    from drake_belief.systems import OccupancyFilterOptions, OccupancyGridFilter

    grid = VoxelGrid((20, 20, 20), 0.05, (-0.5, -0.5, 0.0))
    dut = OccupancyGridFilter(
        grid,
        None,
        [panda.instance],
        0.1,
        plant=panda.plant,
        options=OccupancyFilterOptions(point_cloud_origin_W=(0.0, 0.0, 1.0)),
    )
    context = dut.CreateDefaultContext()
    from pydrake.perception import PointCloud

    cloud = PointCloud(1)
    cloud.mutable_xyzs()[:] = np.array([[0.1], [0.1], [0.4]])
    dut.get_point_cloud_W_input_port().FixValue(context, cloud)
    with pytest.raises(InvalidSensorDataError, match="'query_object' is not connected"):
        dut.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    assert not dut.get_filter_state(context).observed.any()
    # Without robot instances nothing is needed.
    plain = OccupancyGridFilter(
        grid, None, [], 0.1, plant=panda.plant, options=OccupancyFilterOptions(point_cloud_origin_W=(0.0, 0.0, 1.0))
    )
    plain_context = plain.CreateDefaultContext()
    plain.get_point_cloud_W_input_port().FixValue(plain_context, cloud)
    plain.CalcForcedUnrestrictedUpdate(plain_context, plain_context.get_mutable_state())
    assert plain.get_filter_state(plain_context).observed.any()


# -- The grid's arithmetic and memory ------------------------------------------------------------------


@pytest.mark.parametrize(
    "shape, resolution, origin, match",
    [
        ((20, 20, 20), 1e-320, (0.0, 0.0, 0.0), "too small"),
        ((20, 20, 20), 1e308, (0.0, 0.0, 0.0), "non-finite upper corner"),
        ((20, 20, 20), 1e-3, (1e9, 0.0, 0.0), "2\\*\\*32 cells"),
        ((10, 10, 10), 0.1, (1.7e308, 0.0, 0.0), "2\\*\\*32 cells"),
        ((10, 10, 10), 1e307, (1.7e308, 0.0, 0.0), "non-finite upper corner"),
    ],
)
def test_grid_arithmetic_is_validated_at_construction(shape, resolution, origin, match):
    with pytest.raises(InvalidGridError, match=match):
        VoxelGrid(shape, resolution, origin)


def test_grid_too_large_for_the_machine_is_a_clear_error_before_allocating():
    available = available_memory_bytes()
    assert available is None or available > 0
    grid = VoxelGrid((2000, 2000, 2000), 0.01)
    with pytest.raises(GridTooLargeError, match=r"\(2000, 2000, 2000\).*8,000,000,000 cells.*needs 52\.2 GiB") as info:
        OccupancyGrid(grid)
    assert isinstance(info.value, MemoryError) and isinstance(info.value, InvalidGridError)


def test_grid_memory_check_uses_the_machines_figure(monkeypatch):
    from drake_belief import _workspace

    monkeypatch.setattr(_workspace, "available_memory_bytes", lambda: 6_999)
    with pytest.raises(GridTooLargeError, match="only 6.8 KiB"):
        OccupancyGrid(VoxelGrid((10, 10, 10), 0.1))  # 7,000 bytes
    monkeypatch.setattr(_workspace, "available_memory_bytes", lambda: None)  # unknown: allocate and see
    assert OccupancyGrid(VoxelGrid((10, 10, 10), 0.1)).log_odds.shape == (10, 10, 10)
