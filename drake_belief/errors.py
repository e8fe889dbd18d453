"""Exception types of drake-belief.

Every bad value raises a subclass of both :class:`DrakeBeliefError` and
:class:`ValueError` (an argument of the wrong type: :class:`InvalidTypeError`,
also a :class:`TypeError`), with a message that names the offending value. A failed
call never changes the state of the object it was called on.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "DrakeBeliefError",
    "InvalidGridError",
    "GridTooLargeError",
    "InvalidProbabilityError",
    "InvalidHypothesesError",
    "CellOutOfGridError",
    "FootprintOutOfGridError",
    "InvalidParameterError",
    "InvalidTypeError",
    "InvalidGeometryError",
    "InvalidMeshError",
    "UnsupportedShapeError",
    "InvalidSensorDataError",
    "BeliefFileError",
    "InconsistentEvidenceError",
    "ContactSetsTooLargeError",
    "MissingPortError",
    "NoSolutionError",
    "MissingDependencyError",
]


class DrakeBeliefError(Exception):
    """Base class of every exception that drake-belief raises on purpose."""


class InvalidGridError(DrakeBeliefError, ValueError):
    """A voxel grid with no cells, a non-positive resolution or a bad origin."""


class GridTooLargeError(InvalidGridError, MemoryError):
    """A grid whose state needs more memory than the machine has available (the message names the size)."""


class InvalidProbabilityError(DrakeBeliefError, ValueError):
    """A probability that is NaN or outside [0, 1], or a prior of 0 or 1."""


class InvalidHypothesesError(DrakeBeliefError, ValueError):
    """Hypothesis probabilities that are negative, NaN or all zero, or mismatched lists."""


class CellOutOfGridError(DrakeBeliefError, IndexError, ValueError):
    """A cell index (flat or 3-D) that is not a cell of the grid."""


class FootprintOutOfGridError(CellOutOfGridError):
    """A footprint holds a cell index that is not a cell of the grid."""


class InvalidParameterError(DrakeBeliefError, ValueError):
    """A bad argument: a mask or point array of the wrong shape or dtype, a bad count or bound."""


class InvalidTypeError(DrakeBeliefError, TypeError, ValueError):
    """An argument of the wrong type (a TypeError, and a ValueError like every other bad value)."""


class InvalidGeometryError(DrakeBeliefError, ValueError):
    """A shape size, pose or centre that is not finite, positive or rigid."""


class InvalidMeshError(InvalidGeometryError):
    """A mesh file that cannot be read as an OBJ, or a mesh that is not closed (the message names the file)."""


class UnsupportedShapeError(InvalidGeometryError):
    """A geometry of a shape that has no object part (the message names the shape and the geometry)."""


class InvalidSensorDataError(DrakeBeliefError, ValueError):
    """Sensor input (points, depth image, intrinsics, pose) of the wrong shape or value."""


class MissingPortError(DrakeBeliefError, RuntimeError):
    """A port the system was built without (for example ``depth_image`` of a filter made without ``camera_info``),
    or an input port the system needs that the diagram left unconnected."""


class NoSolutionError(DrakeBeliefError, RuntimeError):
    """A solver found no solution (for example inverse kinematics for an unreachable hand pose)."""


class MissingDependencyError(DrakeBeliefError, ImportError):
    """An optional dependency is not installed (the message names the extra that brings it)."""


class BeliefFileError(DrakeBeliefError, ValueError):
    """A belief file that is not one drake-belief wrote, or that is damaged."""


class InconsistentEvidenceError(DrakeBeliefError):
    """The evidence rules out every joint hypothesis of some objects.

    Attributes:
        object_indices: indices (into the list given to ``fuse``) of the objects involved.
        object_names: their names (the index as a string for unnamed objects).
    """

    def __init__(self, object_indices: Sequence[int], object_names: Sequence[str], detail: str = ""):
        self.object_indices = tuple(int(i) for i in object_indices)
        self.object_names = tuple(object_names)
        if self.object_indices:
            message = "the evidence rules out every joint hypothesis of object(s) " + ", ".join(
                f"{name!r} (index {i})" for i, name in zip(self.object_indices, self.object_names)
            )
        else:  # evidence about no object (a contact set that no object reaches)
            message = "the evidence is inconsistent"
        if detail:
            message += f": {detail}"
        super().__init__(message)


class ContactSetsTooLargeError(InvalidParameterError):
    """Contact sets whose exact conditioning would cost more than the stated bound.

    Raised for a component of overlapping contact sets with more sets or more
    (cells x 2^sets) work than :mod:`drake_belief.contact_sets` allows, or for a
    group of objects coupled by contact sets whose joint is too large to
    enumerate (the message names the sizes and the bound).
    """
