"""The occupancy filter's state and its pure helpers (no Drake system here).

:class:`OccupancyFilterState` (the grid, the robot's cells, the link contacts'
sets), :class:`RobotMotionRecord` (the robot's motion since the last update),
:func:`state_from_grid` and :func:`contact_cells` (the cells near contact
points). :class:`~drake_belief.systems.OccupancyGridFilter` keeps them in its
context; :mod:`drake_belief.systems.occupancy_filter` re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_belief.footprints import sphere_footprint
from drake_belief.grid import OccupancyGrid
from drake_belief.voxel_grid import VoxelGrid


@dataclass
class OccupancyFilterState:
    """The filter's state: the grid (log-odds, observed and swept masks) and the robot's cells.

    A state is never changed once it is in a Context: an update works on a copy
    of the grid and stores a new state, so the ``occupancy`` output can share
    the state's arrays instead of copying them.

    Attributes:
        occupancy: the OccupancyGrid (do not modify it; copy it first).
        robot_cells: bool array of ``grid.shape`` (read-only): the cells wholly
            inside the robot at the last update.
        contact_sets: the link contacts' sets kept so far (sorted flat
            indices, read-only; :func:`~drake_belief.systems.link_contacts.add_contact_set`).
    """

    occupancy: OccupancyGrid
    robot_cells: np.ndarray
    contact_sets: tuple[np.ndarray, ...] = ()

    @property
    def log_odds(self) -> np.ndarray:
        """float32 occupancy log-odds (read-only view)."""
        return self.occupancy.log_odds

    @property
    def observed(self) -> np.ndarray:
        """bool: the cell has evidence (read-only view)."""
        return self.occupancy.observed

    @property
    def swept(self) -> np.ndarray:
        """bool: the robot occupied the cell without contact (read-only view)."""
        return self.occupancy.swept

    def copy(self) -> OccupancyFilterState:
        return OccupancyFilterState(self.occupancy.copy(), read_only(self.robot_cells.copy()), self.contact_sets)

    def __deepcopy__(self, memo: dict) -> OccupancyFilterState:
        # pydrake deep-copies a Python state value whenever it clones a context: the grid's copy shares its
        # arrays copy-on-write (a later update of either copies them first), and robot_cells is read-only.
        return OccupancyFilterState(self.occupancy.copy(), self.robot_cells, self.contact_sets)


def read_only(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only (in place)."""
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class RobotMotionRecord:
    """The filter's record of the robot's motion since its last update (with a robot query).

    Attributes:
        configuration: the robot query's configuration at the last update (None before the first).
        samples: the configurations recorded since (``motion_substeps`` > 1).
        contact: a contact was reported at the last update.
    """

    configuration: np.ndarray | None = None
    samples: tuple[np.ndarray, ...] = ()
    contact: bool = False


def state_from_grid(occupancy: OccupancyGrid) -> OccupancyFilterState:
    """A state holding a copy of ``occupancy`` and no robot cells."""
    return OccupancyFilterState(occupancy.copy(), read_only(np.zeros(occupancy.grid.shape, dtype=bool)))


def contact_cells(grid: VoxelGrid, contacts_W: np.ndarray, radius: float) -> np.ndarray:
    """Flat indices (sorted, unique) of the cells whose centres lie within ``radius`` of some contact point."""
    cells = [sphere_footprint(grid, radius, point) for point in contacts_W]
    if not cells:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.concatenate(cells)).astype(np.int64)


__all__ = [
    "OccupancyFilterState",
    "RobotMotionRecord",
    "contact_cells",
    "read_only",
    "state_from_grid",
]
