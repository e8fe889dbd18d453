"""The occupancy grid (the paper's metric filter, Sec. III) and the one update of its cells.

An :class:`OccupancyGrid` stores per-cell log-odds (float32, as OctoMap), which
cells were ever observed, and which cells the robot swept without contact, over
a :class:`~drake_belief.voxel_grid.VoxelGrid`. It owns every update of them
(point clouds, depth images, hit and miss cells, contacts, swept masks), and
every log-odds change goes through one clamp-and-update routine, OctoMap's
``updateNode``, with the :class:`~drake_belief.sensor_model.SensorModel`'s
parameters. The process-wide work arrays, thread default, memory check and
copy-on-write it relies on are in ``drake_belief._workspace``; a scan's checked
arguments and rays, and its :class:`~drake_belief.scan_rays.IntegrationStats`,
come from :mod:`drake_belief.scan_rays`.
"""

from __future__ import annotations

import contextlib
import itertools
import threading
from collections.abc import Iterator

import numpy as np

from drake_belief import _ray_selection, _raycast, _workspace, scan_rays
from drake_belief._validation import is_real, validate_real_array
from drake_belief.errors import InvalidProbabilityError, InvalidTypeError
from drake_belief.scan_rays import IntegrationStats
from drake_belief.sensor_model import (
    SensorModel,
    fusion_probabilities_of,
    logit,
    probability_from_log_odds,
    update_log_odds,
    validate_prior,
    validate_probability_array,
)
from drake_belief.voxel_grid import VoxelGrid, cell_indices, cell_mask

ArrayLike = np.typing.ArrayLike


# Every state of every grid in this process gets a new number (see OccupancyGrid.state_id).
_STATE_IDS = itertools.count(1)


class OccupancyGrid:
    """Per-cell occupancy log-odds with an observed mask and a swept mask.

    This is the metric filter of the paper: every cell starts at the prior psi
    and is updated independently. ``log_odds`` holds log(p / (1 - p)) in float32
    (OctoMap's precision). ``observed`` records cells that were ever updated, so
    "unknown" differs from "at the prior". ``swept`` records cells that the
    robot's body occupied without contact (Sec. VI-C); fusion treats them as
    observed empty with occupancy ``swept_occupancy``.

    The grid owns every update (point clouds, depth images, hit and miss
    cells, contacts, swept masks), with one update path and one
    clamp-and-update routine, as OctoMap's ``OccupancyOcTreeBase`` does. An update writes only the cells it touches,
    so a scan costs what it touches, not the grid's size.

    Copy-on-write: :meth:`copy` (and ``fuse``'s snapshot, and a Drake context's
    clone) shares the state arrays instead of copying them, and the arrays are
    read-only. An update writes an array in place only when no one else holds
    it (no copy of the grid, no array handed out by ``log_odds``, ``observed``
    or ``swept`` and still referenced): otherwise it first copies that array.
    So a copy, or an array read earlier, never sees a later update.

    Threads: one thread may update the grid while others read it (``fuse``,
    :meth:`copy`, :meth:`probabilities`, the state properties). Each grid has
    a lock that every update holds from its copy-on-write decision to the end
    of its write, and that every read holds while it takes its references to
    the state arrays; so every read sees one whole state the grid had, and
    nothing it got changes later. Two reads of the live grid (``log_odds``,
    then ``swept``) may see two states: read a :meth:`copy` for one state.
    Updates from two threads are serialised. The lock is each grid's own: a
    copy, deep copy or unpickled grid gets a new one.

    Args:
        grid: the voxel grid.
        prior: psi, the prior probability that a cell holds stuff, in (0, 1).
        sensor_model: OctoMap-style hit / miss / clamping parameters.
        swept_occupancy: occupancy that fusion uses for swept cells, in (0, 1);
            small but not 0 so that a slightly wrong robot model cannot make the
            belief inconsistent.

    Raises:
        InvalidProbabilityError: a prior of 0 or 1 (or NaN), a swept occupancy outside (0, 1).
        GridTooLargeError: the grid's state (7 bytes per cell) needs more memory
            than the machine has available (the message names the size).
    """

    # The state: read-only arrays of ``grid.shape``, set in ``__dict__`` (``_replace``, ``_writable``).
    _log_odds: np.ndarray
    _observed: np.ndarray
    _swept: np.ndarray

    def __init__(
        self,
        grid: VoxelGrid,
        prior: float = 0.5,
        sensor_model: SensorModel | None = None,
        swept_occupancy: float = 0.001,
    ):
        if not isinstance(grid, VoxelGrid):
            raise InvalidTypeError(f"grid must be a VoxelGrid, got {type(grid).__name__}")
        self._grid = grid
        for value, name in ((prior, "prior"), (swept_occupancy, "swept_occupancy")):
            if not is_real(value):  # not a bool, a string or an array that float() would take
                raise InvalidProbabilityError(f"{name} must be a number in (0, 1), got {value!r}")
        self._prior = validate_prior(prior)
        self._swept_occupancy = validate_prior(swept_occupancy, "swept_occupancy")
        self._sensor_model = sensor_model if sensor_model is not None else SensorModel()
        if not isinstance(self._sensor_model, SensorModel):
            raise InvalidTypeError(f"sensor_model must be a SensorModel, got {type(sensor_model).__name__}")
        _workspace.check_memory_for_grid(grid.shape, grid.num_cells)
        self._lock = threading.Lock()  # taken by every update and by every read of the state (see the class)
        self._marks = self._dirty = None
        try:
            self.reset()
        except MemoryError:
            raise _workspace.allocation_failed(grid.shape, grid.num_cells) from None

    # -- parameters ------------------------------------------------------------
    @property
    def grid(self) -> VoxelGrid:
        return self._grid

    @property
    def prior(self) -> float:
        """psi, as given."""
        return self._prior

    @property
    def prior_log_odds(self) -> np.float32:
        """logit(psi) in the grid's float32 precision: the value of an untouched cell."""
        return np.float32(logit(self._prior))

    @property
    def effective_prior(self) -> float:
        """psi as the grid stores it (float32 log-odds): the value fusion divides by."""
        return float(probability_from_log_odds(self.prior_log_odds))

    @property
    def sensor_model(self) -> SensorModel:
        return self._sensor_model

    @property
    def swept_occupancy(self) -> float:
        return self._swept_occupancy

    # -- state (read-only; change it through the methods) --------------------------
    @property
    def log_odds(self) -> np.ndarray:
        """float32 array of ``grid.shape`` (read-only; later updates never change it)."""
        with self._lock:
            return self._log_odds

    @property
    def observed(self) -> np.ndarray:
        """bool array of ``grid.shape``: has the cell ever been updated (read-only; later updates never change it)."""
        with self._lock:
            return self._observed

    @property
    def swept(self) -> np.ndarray:
        """bool array of ``grid.shape``: swept by the robot without contact (read-only; never changed later)."""
        with self._lock:
            return self._swept

    @property
    def state_id(self) -> int:
        """A number that changes whenever this grid's state changes, shared by copies that share the state.

        Updates may write the state arrays in place (copy-on-write), so the
        identity of ``log_odds`` does not tell two states apart; this does. A
        value computed from the state (say, fusion probabilities) can be kept
        under this key. Unique within the process (an unpickled grid gets a new one).
        With other threads updating the grid, read it from a :meth:`copy` (whose
        state, and so whose ``state_id``, never changes unless the copy itself is updated).
        """
        with self._lock:
            return self._state_id

    def probabilities(self) -> np.ndarray:
        """P(m_j occupied | w_j) for every cell, float64 array of ``grid.shape``."""
        with self._lock:
            log_odds = self._log_odds  # held, so an update copies it before writing
        return probability_from_log_odds(log_odds)

    def fusion_probabilities(self) -> np.ndarray:
        """The p_j that fusion uses: :meth:`probabilities`, with swept cells at ``swept_occupancy``."""
        with self._lock:
            log_odds, swept = self._log_odds, self._swept  # one state; held, so an update copies them first
        return fusion_probabilities_of(log_odds, swept, self._swept_occupancy)

    # -- setting state -----------------------------------------------------------
    def set_probabilities(self, probabilities: ArrayLike, observed: ArrayLike | None = None) -> None:
        """Set P(m_j occupied | w_j) of every cell directly (no clamping).

        Args:
            probabilities: array of ``grid.shape`` in [0, 1]; 0 and 1 are allowed
                and mean certainly free / occupied.
            observed: the observed cells (a cell set, as for :meth:`integrate_hits`); by default the cells observed
                before, and every cell whose value differs from the prior.

        Raises:
            InvalidProbabilityError: wrong shape, NaN or a value outside [0, 1]
                (the grid is left unchanged).
            InvalidParameterError: an ``observed`` mask of the wrong shape or dtype.
        """
        values = validate_probability_array(
            validate_real_array(probabilities, "probabilities", InvalidProbabilityError),
            self._grid.shape,
            "probabilities",
        )
        with np.errstate(divide="ignore"):
            log_odds = np.log(values) - np.log1p(-values)
        self.set_log_odds(log_odds, observed)

    def set_log_odds(self, log_odds: ArrayLike, observed: ArrayLike | None = None) -> None:
        """Set the log-odds of every cell directly (float32; +-inf allowed, NaN not).

        Args:
            log_odds: array of ``grid.shape``.
            observed: the observed cells (a cell set, as for :meth:`integrate_hits`); by default the cells observed
                before, and every cell whose value differs from the prior.

        Raises:
            InvalidProbabilityError: wrong shape, NaN, or a finite value beyond float32 (the grid is left unchanged).
            InvalidParameterError: an ``observed`` mask of the wrong shape or dtype.
        """
        values = np.asarray(validate_real_array(log_odds, "log_odds", InvalidProbabilityError), dtype=np.float64)
        beyond = np.isfinite(values) & (np.abs(values) > np.finfo(np.float32).max)
        if np.any(beyond):  # float32 would turn it into +-inf: certainty the caller did not ask for
            raise InvalidProbabilityError(
                f"log_odds must be +-inf or within float32's range; got {float(values[beyond][0])!r}"
            )
        array = np.array(values, dtype=np.float32, order="C")
        if array.shape != self._grid.shape:
            raise InvalidProbabilityError(f"log_odds must have shape {self._grid.shape}, got {array.shape}")
        if np.any(np.isnan(array)):
            where = tuple(int(v) for v in np.argwhere(np.isnan(array))[0])
            raise InvalidProbabilityError(f"log_odds must not be NaN; got NaN at cell {where}")
        observed_mask = self._validate_mask(observed, "observed") if observed is not None else None
        with self._lock:
            if observed_mask is None:
                observed_mask = self._observed | (array != self.prior_log_odds)
            self._replace(log_odds=array, observed=observed_mask)

    # -- sensor integration --------------------------------------------------------
    def integrate_points(
        self,
        points_W: ArrayLike,
        sensor_origin_W: ArrayLike,
        max_range: float | None = None,
        *,
        every_ray: bool = False,
        threads: int | None = None,
        free_only: ArrayLike | None = None,
    ) -> IntegrationStats:
        """Integrate one point cloud scan, with OctoMap's semantics (:mod:`drake_belief.integration`).

        Each point casts a ray from the sensor origin: cells crossed before the
        point's cell are free, the point's cell is occupied; each cell is
        updated at most once per scan (occupied over free), with clamping
        (OctoMap's ``insertPointCloud`` with ``discretize = false``). Cells set
        to probability 0 or 1 stay there unless seen the other way, which moves
        them to the clamping bound.

        Args:
            points_W: (N, 3) float array of points in the world frame; rows with
                NaN or +-inf are skipped and counted.
            sensor_origin_W: the sensor position in the world frame.
            max_range: rays longer than this are cut there and update free cells
                only; None for no limit.
            every_ray: cast every ray instead of collapsing rays that end in one
                crowded cell (exact OctoMap semantics, slower on dense clouds).
            threads: threads that cast the rays (the result is the same for
                any number); None for the default, 2 (1 on a one-core machine).
                Small scans use one thread whatever this says.
            free_only: None, or an (N,) bool mask of points whose rays carve
                free space up to the point and hit nothing there (like a ray
                cut at max range; counted as cut).

        Returns:
            Counts of points integrated, skipped, cut, and of cells hit and freed.

        Raises:
            InvalidSensorDataError: bad shapes, dtypes or values, an ``every_ray``
                that is not a bool, or a sensor origin so far from the grid (more than 2**32 cells) that its
                rays cannot be cast to a cell's precision (the grid is left unchanged).
            InvalidParameterError: ``threads`` not None or an int from 1 to 64.
        """
        rays = scan_rays.point_cloud_rays(
            self._grid, points_W, sensor_origin_W, max_range, every_ray, threads, free_only
        )
        hit, freed = self._cast_and_update(rays.origin_units, rays.ends, rays.cut, rays.collapse, rays.threads)
        return rays.stats(hit, freed)

    def integrate_depth_image(
        self,
        depth: ArrayLike,
        intrinsics: object,
        X_WC: ArrayLike,
        max_range: float | None = None,
        no_return_is_free: bool = True,
        *,
        threads: int | None = None,
        free_only: ArrayLike | None = None,
    ) -> IntegrationStats:
        """Integrate one depth image (Drake's convention), with OctoMap's semantics.

        Each pixel with a return is back-projected (:func:`drake_belief.camera.back_project`)
        and integrated as by :meth:`integrate_points` with the camera position
        as the sensor origin. Pixel values follow Drake's convention: metres
        along the optical axis; 0 means closer than the camera's minimum depth
        (skipped), +inf farther than its maximum (no return), NaN invalid
        (skipped). With ``no_return_is_free`` and a ``max_range`` (the sensor's
        range), a no-return pixel's ray carves free space up to ``max_range``
        (and, like a cut ray, leaves the cell at max range alone); without a
        ``max_range`` the extent of that free space is unknown, so no-return
        pixels are skipped and counted as non-finite.

        Args:
            depth: (height, width) float32/float64 depth in metres: 0 too close,
                +inf no return, NaN invalid.
            intrinsics: a :class:`~drake_belief.camera.PinholeIntrinsics` or
                any object with ``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy``.
            X_WC: pose of the camera C (x right, y down, z forward) in the world:
                a 4x4 array or a pydrake ``RigidTransform``.
            max_range: rays longer than this are cut there; None for no limit.
            no_return_is_free: with a ``max_range``, no-return pixels carve free
                space along their ray up to ``max_range``.
            threads: threads that cast the rays, as in :meth:`integrate_points`.
            free_only: None, or a (height, width) bool mask of pixels whose
                rays carve free space up to their point and hit nothing there
                (like a ray cut at max range; counted as cut): returns on
                geometry that is known, not evidence of an obstacle.

        Returns:
            Counts of pixels integrated, skipped, cut, carved, and of cells hit and freed.

        Raises:
            InvalidSensorDataError: bad shapes, dtypes, intrinsics, pose or values,
                or a camera so far from the grid (more than 2**32 cells) that its
                rays cannot be cast to a cell's precision (the grid is left unchanged).
            InvalidParameterError: ``threads`` not None or an int from 1 to 64.
        """
        rays = scan_rays.depth_image_rays(
            self._grid, depth, intrinsics, X_WC, max_range, no_return_is_free, threads, free_only
        )
        hit, freed = self._cast_and_update(rays.origin_units, rays.ends, rays.cut, rays.collapse, rays.threads)
        return rays.stats(hit, freed)

    def integrate_hits(self, cells: ArrayLike) -> int:
        """One occupied (hit) update of the given cells, clamped as the sensor model says.

        Args:
            cells: a cell set (:func:`~drake_belief.voxel_grid.cell_indices`): a
                bool mask of ``grid.shape``, or integer flat indices (each updated
                once, however often listed); an integer array of the grid's shape is refused.

        Returns:
            The number of cells updated.

        Raises:
            CellOutOfGridError: an index outside the grid; InvalidParameterError:
                a mask of the wrong shape, an integer array of more than one
                dimension, or another dtype. The grid is left unchanged.
        """
        flat = self._cells_argument(cells)
        with self._lock:
            self._update((flat, self._sensor_model.hit_log_odds))
        return int(flat.shape[0])

    def integrate_misses(self, cells: ArrayLike) -> int:
        """One free (miss) update of the given cells, clamped as the sensor model says.

        Args:
            cells: a cell set, as for :meth:`integrate_hits`.

        Returns:
            The number of cells updated.

        Raises:
            CellOutOfGridError: an index outside the grid; InvalidParameterError:
                a bad cell set (as for :meth:`integrate_hits`). The grid is left unchanged.
        """
        flat = self._cells_argument(cells)
        with self._lock:
            self._update((flat, self._sensor_model.miss_log_odds))
        return int(flat.shape[0])

    def integrate_contacts(self, cells: ArrayLike) -> int:
        """The contact rule: touched cells get one hit update each and are no longer swept.

        A cell the robot touched may hold something, so it is updated as
        occupied (as by :meth:`integrate_hits`) and taken out of the swept mask
        (a swept cell is one the robot occupied without contact). Which cells a
        contact touches (for example those within a radius of the contact point,
        :func:`~drake_belief.footprints.sphere_footprint`) is the caller's choice.

        Args:
            cells: a cell set, as for :meth:`integrate_hits`.

        Returns:
            The number of cells updated.

        Raises:
            CellOutOfGridError: an index outside the grid; InvalidParameterError:
                a bad cell set (as for :meth:`integrate_hits`). The grid (and its
                ``state_id``) is left unchanged.
        """
        flat = self._cells_argument(cells)
        with self._lock:  # one update: no reader sees the hits without the swept cells cleared
            self._update((flat, self._sensor_model.hit_log_odds))
            if np.any(self._swept.reshape(-1)[flat]):
                with self._writing("_swept") as (swept,):
                    swept.reshape(-1)[flat] = False
        return int(flat.shape[0])

    # -- swept cells ---------------------------------------------------------------
    def mark_swept(self, mask: ArrayLike) -> None:
        """Add cells to the swept mask (a cell set, as for :meth:`integrate_hits`); they stay swept."""
        cells = self._validate_mask(mask, "swept mask")
        with self._lock, self._writing("_swept") as (swept,):
            np.logical_or(swept, cells, out=swept)

    def set_swept(self, mask: ArrayLike) -> None:
        """Replace the swept mask by a cell set (as for :meth:`integrate_hits`)."""
        cells = self._validate_mask(mask, "swept mask")
        with self._lock:
            self._replace(swept=cells)

    def reset(self) -> None:
        """Forget all evidence: every cell back at the prior, unobserved, unswept."""
        shape = self._grid.shape
        log_odds = np.full(shape, self.prior_log_odds, dtype=np.float32)
        observed, swept = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=bool)
        with self._lock:
            self._replace(log_odds=log_odds, observed=observed, swept=swept)

    def copy(self) -> OccupancyGrid:
        """An independent copy: changing either grid later leaves the other as it was.

        Costs nothing per cell: the copy shares the state arrays, and whichever
        grid is updated first copies them then (copy-on-write). Safe while
        another thread updates this grid: the copy holds one whole state, the
        one before or the one after that update, and is never written by it.
        """
        other = OccupancyGrid.__new__(OccupancyGrid)
        with self._lock:  # one whole state, held before any update can decide to write it in place
            other.__dict__.update(self.__dict__)
        other._lock = threading.Lock()  # each grid its own lock
        other._marks = other._dirty = None  # a scan's work arrays are each grid's own
        return other

    def __copy__(self) -> OccupancyGrid:
        return self.copy()

    def __deepcopy__(self, memo: dict) -> OccupancyGrid:
        # Sharing is safe (copy-on-write), and it makes a Drake context's clone of a state holding a grid cheap.
        return self.copy()

    def __getstate__(self) -> dict:
        with self._lock:  # one whole state, as copy() takes it
            state = self.__dict__.copy()
        del state["_lock"]  # a lock does not pickle; the unpickled grid gets its own
        state["_marks"] = state["_dirty"] = None  # work arrays, all zero: not worth pickling
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()
        self._state_id = next(_STATE_IDS)  # ids are per process
        for name in ("_log_odds", "_observed", "_swept"):
            self.__dict__[name].setflags(write=False)

    # -- internals -----------------------------------------------------------------
    def _cast_and_update(
        self, origin_units: np.ndarray, ends: np.ndarray, cut: np.ndarray, collapse: bool, threads: int = 1
    ) -> tuple[int, int]:
        """Mark hits, cast the rays, then update each marked cell once; returns (cells hit, cells freed)."""
        if ends.shape[0] == 0:
            return 0, 0
        with self._lock:  # the work arrays too are the grid's: one scan at a time
            return self._cast_and_update_locked(origin_units, ends, cut, collapse, threads)

    def _cast_and_update_locked(
        self, origin_units: np.ndarray, ends: np.ndarray, cut: np.ndarray, collapse: bool, threads: int
    ) -> tuple[int, int]:
        if self._marks is None:  # a scan's work arrays, zero between scans: a gone grid's, or new ones
            self._marks, self._dirty = _workspace.take_work_arrays(self, self._grid.num_cells)
        rays = _ray_selection.select_rays(
            origin_units,
            ends,
            cut,
            collapse,
            _ray_selection.EXTREME_DIRECTIONS,
            _ray_selection.EDGE_BIN_FACTOR,
            threads,
        )
        shape = np.array(self._grid.shape, dtype=np.int64)
        # Casting every ray is OctoMap's semantics: rays ending on a cell boundary are cast in its arithmetic.
        frame = _raycast.NO_FRAME
        if not collapse:
            scale, shift, aligned = self._grid.unit_transform
            frame = _raycast.octomap_frame(scale, shift, aligned, self._grid.resolution)
        hits, frees = _raycast.mark_scan_threaded(
            origin_units, ends, cut, rays, shape, self._marks, self._dirty, threads, frame
        )
        self._update((hits, self._sensor_model.hit_log_odds), (frees, self._sensor_model.miss_log_odds))
        return int(hits.shape[0]), int(frees.shape[0])

    def _update(self, *updates: tuple[np.ndarray, np.float32]) -> None:
        """The one update path (OctoMap's ``updateNode``): each ``(cells, log-odds update)`` in turn.

        Every log-odds change of the grid comes here: a scan's hits then its
        frees, hit cells, miss cells, contacts. ``cells`` are validated flat
        indices, each listed once per update; nothing is written when no cell is listed.
        The caller holds ``_lock``.
        """
        if not any(cells.shape[0] for cells, _ in updates):
            return
        model = self._sensor_model
        with self._writing("_log_odds", "_observed") as (log_odds, observed):
            for cells, update in updates:
                update_log_odds(
                    log_odds.reshape(-1),
                    observed.reshape(-1),
                    cells,
                    update,
                    model.clamping_min_log_odds,
                    model.clamping_max_log_odds,
                )

    @contextlib.contextmanager
    def _writing(self, *names: str) -> Iterator[tuple[np.ndarray, ...]]:
        """The state arrays ``names``, this grid's own (:meth:`_writable`), writable inside the block only.

        The caller holds ``_lock`` from before this block to after it: the
        copy-on-write decision and the write are one step for every other thread.
        """
        arrays = tuple(self._writable(name) for name in names)
        for array in arrays:
            array.setflags(write=True)
        try:
            yield arrays
        finally:
            for array in arrays:
                array.setflags(write=False)

    def _cells_argument(self, cells: ArrayLike) -> np.ndarray:
        """Unique flat indices of a cell set (:func:`~drake_belief.voxel_grid.cell_indices`: mask or flat indices)."""
        return cell_indices(self._grid, cells)

    def _writable(self, name: str) -> np.ndarray:
        """The state array ``name``, copied first unless this grid is its only holder (copy-on-write)."""
        self._state_id = next(_STATE_IDS)  # the caller is about to change the state
        return _workspace.owned_array(self, name)

    def _replace(
        self, log_odds: np.ndarray | None = None, observed: np.ndarray | None = None, swept: np.ndarray | None = None
    ) -> None:
        """Make already-validated C-ordered arrays of this grid's own the state, read-only (caller holds ``_lock``)."""
        self._state_id = next(_STATE_IDS)
        for name, array in (("_log_odds", log_odds), ("_observed", observed), ("_swept", swept)):
            if array is not None:
                if array.base is not None:  # copy-on-write counts references to the array that owns the data
                    array = array.copy()
                array.setflags(write=False)
                self.__dict__[name] = array

    def _validate_mask(self, mask: ArrayLike, name: str) -> np.ndarray:
        """A new C-ordered bool array of ``grid.shape`` from a cell set (a bool mask or flat indices)."""
        return cell_mask(self._grid, mask, name)

    def __repr__(self) -> str:
        with self._lock:
            observed, swept = self._observed, self._swept
        return (
            f"OccupancyGrid({self._grid!r}, prior={self._prior!r}, "
            f"observed_cells={int(observed.sum())}, swept_cells={int(swept.sum())})"
        )


__all__ = ["OccupancyGrid"]
