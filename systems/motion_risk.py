"""The collision risk of a robot motion on a fused belief, and the checks of a posterior and a robot cell query.

:func:`motion_collision_probability` is ``collision_probability``
(``drake_belief.planning``) of the cells a motion touches
(:class:`~drake_belief.systems.motion.RobotCellQuery`), less the robot's own
current cells. The planners (``planning.py``, ``risk_planning.py``) share its
argument checks.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drake_belief._validation import check_object_index
from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.planning import check_posterior, collision_probability, flat_cells
from drake_belief.posterior import Posterior
from drake_belief.systems.motion import RobotCellQuery


def motion_collision_probability(
    posterior: Posterior,
    query: RobotCellQuery,
    motion,
    *,
    current=None,
    ignore_objects: Sequence[int] = (),
    stuff_cells=None,
) -> float:
    """Risk of a motion: ``collision_probability`` of its touched cells minus the robot's own current cells.

    The robot's current cells (touched at ``current``, by default the motion's
    first configuration) are taken out: the robot is there now, so the grid's
    evidence there is of the robot.

    Args:
        posterior: a fused :class:`~drake_belief.posterior.Posterior` on ``query.grid``.
        query: the :class:`RobotCellQuery` of the robot.
        motion: a ``Trajectory`` or a sequence of configurations.
        current: the robot's current configuration (default: the motion's start).
        ignore_objects: objects whose own footprints do not count as collisions
            (see :func:`drake_belief.planning.collision_probability`): a
            sequence of object indices, such as ``[0]``.
        stuff_cells: where stuff counts (a cell set, as in ``collision_probability``; default everywhere).

    Raises:
        InvalidTypeError: a posterior that is not a ``Posterior`` or a query that
            is not a ``RobotCellQuery``.
        InvalidParameterError: a posterior on another grid than the query's, an
            ``ignore_objects`` that is not a sequence of object indices (a bare
            index included), a bad ``stuff_cells``, or a bad motion or ``current``
            (see :meth:`RobotCellQuery.motion_cells`); all checked before any
            motion cell is computed.
    """
    check_posterior_and_query(posterior, query)
    ignore = check_ignore_objects(ignore_objects, len(posterior.objects))
    start = None if current is None else query.check_configuration(current, "current")
    stuff = None if stuff_cells is None else flat_cells(posterior.grid, stuff_cells, "stuff_cells")
    cells = query.motion_cells(motion)
    own, _ = query.cells_at(cells.configurations[0] if start is None else start)
    return collision_probability(posterior, cells.touched & ~own, ignore_objects=ignore, stuff_cells=stuff)


def check_posterior_and_query(posterior: object, query: object) -> None:
    """Raise unless ``posterior`` is a ``Posterior`` and ``query`` a ``RobotCellQuery`` on the same grid.

    Raises:
        InvalidTypeError: either of the wrong type (named).
        InvalidParameterError: the grids differ (both shapes named).
    """
    fused = check_posterior(posterior)
    if not isinstance(query, RobotCellQuery):
        raise InvalidTypeError(f"query must be a RobotCellQuery, got {type(query).__name__}")
    grid, other = fused.grid, query.grid
    same = (
        grid.shape == other.shape
        and grid.resolution == other.resolution
        and np.array_equal(np.asarray(grid.origin), np.asarray(other.origin))
    )
    if not same:
        raise InvalidParameterError(
            f"the posterior's grid (shape {grid.shape}, resolution {grid.resolution}, origin "
            f"{tuple(np.asarray(grid.origin).tolist())}) is not the query's (shape {other.shape}, "
            f"resolution {other.resolution}, origin {tuple(np.asarray(other.origin).tolist())})"
        )


def check_ignore_objects(ignore_objects: object, count: int) -> list[int]:
    """``ignore_objects`` as a list of object indices of ``count`` fused objects.

    Raises:
        InvalidParameterError: not a sequence (a bare index, a string, None), or
            an entry that is not an index in [0, count) (both named).
    """
    sequence = isinstance(ignore_objects, (Sequence, np.ndarray, set, frozenset))
    if isinstance(ignore_objects, (str, bytes)) or not sequence:
        raise InvalidParameterError(
            f"ignore_objects must be a sequence of object indices (such as [0]), got {ignore_objects!r}"
        )
    return [check_object_index(count, index) for index in ignore_objects]


__all__ = [
    "check_ignore_objects",
    "check_posterior_and_query",
    "motion_collision_probability",
]
